"""Rotations and rigid frames: one home for them, on pinocchio's rotation functions.

The planner's samplers, the collision model, the simulator and perception all turn yaw
angles, URDF roll-pitch-yaw triples and rotation matrices into one another; each used to
carry its own hand-written formulas (a Shepperd quaternion, two roll-pitch-yaw matrices,
several yaw matrices). They now share these functions, which call pinocchio (Eigen)
rather than scipy's ``Rotation``: a hundred times faster per call (0.3 vs 29 microseconds,
and the samplers make thousands), and a third of the import time (0.16 vs 0.49 s, paid by
everything that reads a lab layout). Conventions:

* poses are 4x4 homogeneous transforms (numpy arrays);
* roll-pitch-yaw is URDF's: fixed axes x, then y, then z (``R = Rz(yaw) Ry(pitch) Rx(roll)``);
* quaternions are (x, y, z, w), the order pybullet and scipy use.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def rot_z(yaw: float) -> np.ndarray:
    """The 3x3 rotation by ``yaw`` (rad) about the world's z axis."""
    return pin.rpy.rpyToMatrix(0.0, 0.0, float(yaw))


def rpy_matrix(rpy) -> np.ndarray:
    """The 3x3 rotation of a URDF ``rpy`` triple (roll about x, pitch about y, yaw about z, fixed axes)."""
    roll, pitch, yaw = (float(a) for a in rpy)
    return pin.rpy.rpyToMatrix(roll, pitch, yaw)


def frame(origin, yaw: float = 0.0, rpy=None) -> np.ndarray:
    """A 4x4 pose at ``origin``, turned by ``yaw`` about z (or by a URDF ``rpy`` triple when given)."""
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw) if rpy is None else rpy_matrix(rpy)
    T[:3, 3] = origin
    return T


def yaw_of(R: np.ndarray) -> float:
    """The heading (rad) of a rotation's x axis in the horizontal plane."""
    R = np.asarray(R, dtype=float)
    return float(np.arctan2(R[1, 0], R[0, 0]))


def quaternion_xyzw(R: np.ndarray) -> list[float]:
    """The (x, y, z, w) unit quaternion of a rotation matrix (pybullet's order)."""
    return pin.Quaternion(np.asarray(R, dtype=float)[:3, :3]).normalized().coeffs().tolist()


def matrix_from_quaternion(q_xyzw) -> np.ndarray:
    """The 3x3 rotation matrix of an (x, y, z, w) quaternion (normalised first)."""
    return pin.Quaternion(np.asarray(q_xyzw, dtype=float)).normalized().matrix()
