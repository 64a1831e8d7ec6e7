"""Scripted arm motions for the simulator's own tests and benchmark (not for skills).

Plain joint-space moves (a cosine-eased straight line, within the velocity limits), side
grasps computed from a vessel pose, and lifts, for driving :class:`SimBackend` without the
planner and the executive. Collisions are not avoided: the kinematic arm does not push
anything, and the truth records contacts. Real runs plan their motions (chembt.motion).
"""

from __future__ import annotations

import numpy as np

from chembt.motion.trajectory import Trajectory
from chembt.robots import side_grasp

CONTROL_PERIOD_S = 0.01


def run_for(backend, seconds: float, period: float = CONTROL_PERIOD_S) -> None:
    """Step at the control period, as the executive does."""
    for _ in range(int(round(seconds / period))):
        backend.step(period)


def joint_move(backend, q_goal, speed: float = 0.6) -> None:
    """Move to ``q_goal`` along a straight joint-space line at about ``speed`` rad/s peak, to the end."""
    q0 = backend.arm.joint_state().positions
    q_goal = np.asarray(q_goal, dtype=float)
    n = max(2, int(np.abs(q_goal - q0).max() / speed / CONTROL_PERIOD_S) + 1)
    s = (1 - np.cos(np.linspace(0, np.pi, n))) / 2
    backend.arm.follow(Trajectory(list(backend.arm.joint_names), CONTROL_PERIOD_S, q0 + np.outer(s, q_goal - q0)))
    while backend.arm.is_following():
        backend.step(CONTROL_PERIOD_S)


def solve_ik(backend, T_world_tcp: np.ndarray) -> np.ndarray:
    q_seed = backend.arm.joint_state().positions
    solutions = backend.robot.ik(
        np.linalg.inv(backend.lab.robot.base) @ T_world_tcp, "tcp", q_seed=q_seed, n_solutions=1, timeout=1.0, rng=0
    )
    if not solutions:
        raise RuntimeError(f"no IK solution for the TCP at {np.round(T_world_tcp[:3, 3], 3).tolist()}")
    return solutions[0]


def side_grasp_tcp(T_vessel: np.ndarray, radius_m: float, height_m: float, lateral_m: float = 0.0) -> np.ndarray:
    """TCP pose for a horizontal side grasp at ``height_m``, approaching from the robot's side.

    ``lateral_m`` moves the TCP along the approach past the axis (to make a grasp miss).
    """
    approach = T_vessel[:2, 3] / np.linalg.norm(T_vessel[:2, 3])
    T_grasped = np.eye(4)
    T_grasped[:3, 0] = [approach[0], approach[1], 0.0]
    T_grasped[:3, 1] = np.cross([0.0, 0.0, 1.0], T_grasped[:3, 0])
    T_grasped[:3, 3] = T_vessel[:3, 3] + [0.0, 0.0, height_m] + lateral_m * T_grasped[:3, 0]
    return T_grasped @ np.linalg.inv(side_grasp(radius_m, height_m).T_tcp_grasped)


def approach_and_close(backend, T_tcp: np.ndarray, retreat_m: float = 0.1) -> None:
    """Open, come in along the approach from ``retreat_m`` back, close and let the fingers settle."""
    backend.gripper.open()
    pre = T_tcp.copy()
    pre[:3, 3] -= retreat_m * T_tcp[:3, 2]
    joint_move(backend, solve_ik(backend, pre))
    joint_move(backend, solve_ik(backend, T_tcp))
    backend.gripper.close()
    while backend.gripper.is_moving():
        backend.step(CONTROL_PERIOD_S)


def release_and_retreat(backend, retreat_m: float = 0.1) -> None:
    backend.gripper.open()
    while backend.gripper.is_moving():
        backend.step(CONTROL_PERIOD_S)
    T = backend.lab.robot.base @ backend.robot.fk(backend.arm.joint_state().positions, "tcp")
    T[:3, 3] -= retreat_m * T[:3, 2]
    joint_move(backend, solve_ik(backend, T))


def moved(T: np.ndarray, dxyz) -> np.ndarray:
    out = T.copy()
    out[:3, 3] += np.asarray(dxyz, dtype=float)
    return out
