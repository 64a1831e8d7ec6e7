"""chembt.geometry (rotations and frames on scipy) and the path helpers of chembt.motion.trajectory."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest

from chembt.geometry import frame, matrix_from_quaternion, quaternion_xyzw, rot_z, rpy_matrix, yaw_of
from chembt.motion.trajectory import Trajectory, joint_line, reversed_trajectory, thinned_path


def _axis(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = [k for k in range(3) if k != axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R if axis != 1 else R.T  # about y the signs of the off-diagonal terms swap


def test_yaw_and_rpy_follow_urdf_conventions():
    assert rot_z(0.4) == pytest.approx(_axis(2, 0.4))
    roll, pitch, yaw = 0.3, -0.7, 1.9
    assert rpy_matrix((roll, pitch, yaw)) == pytest.approx(_axis(2, yaw) @ _axis(1, pitch) @ _axis(0, roll))
    T = frame((0.1, 0.2, 0.3), 0.5)
    assert T[:3, 3] == pytest.approx([0.1, 0.2, 0.3]) and T[:3, :3] == pytest.approx(rot_z(0.5))
    assert frame((0, 0, 0), 9.0, rpy=(roll, pitch, yaw))[:3, :3] == pytest.approx(rpy_matrix((roll, pitch, yaw)))
    assert yaw_of(rot_z(-2.5)) == pytest.approx(-2.5)
    assert np.array_equal(frame((0, 0, 0))[:3, :3], np.eye(3))  # yaw 0 is exactly the identity (plans depend on it)


def test_quaternions_agree_with_pybullet():
    rng = np.random.default_rng(0)
    for _ in range(20):
        R = rpy_matrix(rng.uniform(-3, 3, 3))
        q = quaternion_xyzw(R)
        assert np.reshape(pybullet.getMatrixFromQuaternion(q), (3, 3)) == pytest.approx(R, abs=1e-12)
        assert matrix_from_quaternion(q) == pytest.approx(R, abs=1e-12)


def test_joint_line_and_its_reverse():
    q_a, q_b = np.zeros(3), np.array([0.05, -0.1, 0.02])
    line = joint_line(q_a, q_b, step_rad=0.01)
    assert line[0] == pytest.approx(q_a) and line[-1] == pytest.approx(q_b)
    assert np.abs(np.diff(line, axis=0)).max() <= 0.01 + 1e-12
    traj = Trajectory(["a", "b", "c"], 0.01, line, meta={"kind": "approach"})
    back = reversed_trajectory(traj)
    assert back.positions[0] == pytest.approx(q_b) and back.velocities[0] == pytest.approx(-traj.velocities[-1])
    assert back.meta == {"kind": "approach", "reversed": True}
    again = reversed_trajectory(back)
    assert np.array_equal(again.positions, traj.positions) and not again.meta["reversed"]


def test_thinned_path_keeps_the_ends_and_bounds_the_step():
    dense = joint_line(np.zeros(2), np.array([1.0, -0.5]), step_rad=0.001)
    thin = thinned_path(dense, 0.03)
    assert len(thin) < len(dense) / 10
    assert thin[0] == pytest.approx(dense[0]) and thin[-1] == pytest.approx(dense[-1])
    assert np.abs(np.diff(thin, axis=0)).max() <= 0.03 + 0.002
