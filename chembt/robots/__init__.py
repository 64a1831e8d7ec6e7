"""Robot models, kinematics and IK: panda7 (Franka Panda) and panda8 (plus a wrist servo).

    robot = load_robot("panda8")
    robot.urdf_path            # absolute path of the generated URDF (pybullet loads the same file)
    robot.joint_names          # arm joints only (7 or 8); robot.finger_joint_names
    robot.lower, .upper, .velocity_limits, .acceleration_limits, .jerk_limits, .home
    robot.fk(q, "tcp")         # 4x4 world pose; frames "flange", "tcp", "hand", any URDF link
    robot.fk(q, "tcp", tool=T_tcp_grasped(r))   # the grasped vessel's frame
    robot.jacobian(q, "tcp")   # 6 x n, LOCAL_WORLD_ALIGNED, linear rows first
    robot.ik(T, "tcp", q_seed=q, n_solutions=4, objective="pose"|"manipulability",
             upright_tolerance=0.1, tool=..., rng=seed, timeout=0.1) -> [q, ...]
    robot.manipulability(q), robot.random_configuration(rng), robot.within_limits(q)

Robots are cached per name (``load_robot`` returns the same object) and thread safe.
See :mod:`chembt.robots.urdf` for how panda8's servo is mounted and limited, and
:mod:`chembt.robots.grasp` for the ``grasped`` frame of a side grasp.
"""

from __future__ import annotations

import threading

from chembt.errors import InputError
from chembt.robots.grasp import SideGrasp, T_tcp_grasped, side_grasp
from chembt.robots.robot import Robot

ROBOT_NAMES = ("panda7", "panda8")

_cache: dict[str, Robot] = {}
_lock = threading.Lock()


def load_robot(name: str) -> Robot:
    """The robot called ``name`` ("panda7" or "panda8"); built once per process."""
    if name not in ROBOT_NAMES:
        raise InputError(f"unknown robot {name!r}: expected one of {', '.join(ROBOT_NAMES)}")
    with _lock:
        robot = _cache.get(name)
        if robot is None:
            robot = _cache[name] = Robot(name)
        return robot


__all__ = ["Robot", "load_robot", "ROBOT_NAMES", "T_tcp_grasped", "side_grasp", "SideGrasp"]
