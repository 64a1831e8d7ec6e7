"""Rotations and rigid frames: one home for them, on scipy's ``Rotation``.

The planner's samplers, the collision model, the simulator and perception all turn yaw
angles, URDF roll-pitch-yaw triples and rotation matrices into one another; each used to
carry its own hand-written formulas (a Shepperd quaternion, two roll-pitch-yaw matrices,
several yaw matrices). They now share these functions. Conventions:

* poses are 4x4 homogeneous transforms (numpy arrays);
* roll-pitch-yaw is URDF's: fixed axes x, then y, then z (``R = Rz(yaw) Ry(pitch) Rx(roll)``);
* quaternions are (x, y, z, w), the order pybullet and scipy use.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rot_z(yaw: float) -> np.ndarray:
    """The 3x3 rotation by ``yaw`` (rad) about the world's z axis."""
    return Rotation.from_euler("z", yaw).as_matrix()


def rpy_matrix(rpy) -> np.ndarray:
    """The 3x3 rotation of a URDF ``rpy`` triple (roll about x, pitch about y, yaw about z, fixed axes)."""
    return Rotation.from_euler("xyz", np.asarray(rpy, dtype=float)).as_matrix()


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
    return Rotation.from_matrix(np.asarray(R, dtype=float)[:3, :3]).as_quat().tolist()


def matrix_from_quaternion(q_xyzw) -> np.ndarray:
    """The 3x3 rotation matrix of an (x, y, z, w) quaternion (normalised first)."""
    return Rotation.from_quat(np.asarray(q_xyzw, dtype=float)).as_matrix()
