"""The Panda's 7 joints and the Franka Hand through franky (PyPI ``franky-control``, the extra ``chembt[franka]``).

franky is an optional extra: it is imported only when an arm or a hand is connected
(:func:`import_franky`), so everything else works without it.
"""

from __future__ import annotations

import math

import numpy as np

from chembt.capabilities import Arm, Clock, Gripper, JointState, TimedTrajectory
from chembt.errors import DeviceError

FRANKY_HINT = "the real arm needs franky: pip install 'chembt[franka]' (PyPI franky-control)"
WAYPOINT_DT_S = 0.05  # trajectory samples handed to franky's motion generator


def import_franky():
    """franky, or a DeviceError that says how to install it."""
    try:
        import franky
    except ImportError:
        raise DeviceError(FRANKY_HINT) from None
    return franky


def waypoint_samples(trajectory: TimedTrajectory, step_s: float = WAYPOINT_DT_S):
    """(position, velocity, minimum milliseconds since the previous one) every ``step_s``,
    ending at rest on the trajectory's last sample: what franky's waypoint motion is given."""
    times = list(np.arange(step_s, trajectory.duration, step_s)) + [trajectory.duration]
    samples: list[tuple[np.ndarray, np.ndarray, int]] = []
    previous = 0.0
    for t in times:
        if t <= previous and samples:
            continue
        index = min(int(round(t / trajectory.dt)), len(trajectory.positions) - 1)
        last = t >= trajectory.duration
        velocity = np.zeros(trajectory.positions.shape[1]) if last else np.asarray(trajectory.velocities[index], float)
        samples.append((trajectory.sample(t), velocity, max(1, int(math.ceil((t - previous) * 1000 - 1e-6)))))
        previous = t
    return samples


class FrankyArm(Arm):
    """The Panda's 7 joints through franky.

    ``follow`` hands franky a dense list of joint waypoints (position and velocity every
    ``WAYPOINT_DT_S``, each with its minimum time), so franky's generator stays on the
    planned path at the planned pace; ``set_joint_velocities`` is a short velocity motion
    renewed on every call.
    """

    def __init__(self, robot_ip: str, joint_names, clock: Clock, dynamics_factor: float = 0.2):
        self.device_id = "arm"
        self.joint_names = tuple(joint_names)
        self._clock = clock
        self._franky = import_franky()
        try:
            self._robot = self._franky.Robot(robot_ip)
            self._robot.recover_from_errors()
            self._robot.relative_dynamics_factor = dynamics_factor
        except Exception as exc:  # franky raises its own types for network and FCI errors
            raise DeviceError(f"arm at {robot_ip}: cannot connect through franky ({exc})") from None
        self.robot_ip = robot_ip

    def joint_state(self) -> JointState:
        state = self._robot.current_joint_state
        return JointState(
            self.joint_names, np.asarray(state.position, float), np.asarray(state.velocity, float), self._clock.now()
        )

    def follow(self, trajectory: TimedTrajectory) -> None:
        if tuple(trajectory.joint_names[:7]) != self.joint_names[:7]:
            raise DeviceError(f"arm: trajectory joints {trajectory.joint_names} are not {self.joint_names}")
        if len(trajectory.joint_names) > 7:
            raise DeviceError("arm: franky drives joints 1-7 only; panda8's servo_joint goes through Panda8Arm")
        start = self.joint_state().positions
        if np.max(np.abs(np.asarray(trajectory.positions[0]) - start)) > 0.01:
            raise DeviceError("arm: the trajectory does not start at the arm's configuration (> 0.01 rad)")
        f = self._franky
        waypoints = [
            f.JointWaypoint(f.JointState(q.tolist(), v.tolist()), minimum_time=f.Duration(ms))
            for q, v, ms in waypoint_samples(trajectory)
        ]
        self._emit("arm_follow", duration_s=trajectory.duration, waypoints=len(waypoints), stamp=self._clock.now())
        self._robot.move(f.JointWaypointMotion(waypoints), asynchronous=True)

    def is_following(self) -> bool:
        return bool(self._robot.poll_motion())

    def set_joint_velocities(self, velocities: np.ndarray) -> None:
        f = self._franky
        self._robot.move(
            f.JointVelocityMotion(np.asarray(velocities, float).tolist(), duration=f.Duration(100)), asynchronous=True
        )

    def stop(self) -> None:
        self._robot.move(self._franky.JointStopMotion(), asynchronous=True)
        self._emit("arm_stop", stamp=self._clock.now())


class FrankyGripper(Gripper):
    """The Franka Hand through franky; ``close`` grasps with a moderate force."""

    def __init__(self, robot_ip: str, speed: float = 0.05, force: float = 20.0):
        self.device_id = "gripper"
        self._franky = import_franky()
        self._gripper = self._franky.Gripper(robot_ip)
        self.speed, self.force = speed, force
        self._future = None

    def open(self) -> None:
        self._future = self._gripper.open_async(self.speed)

    def close(self) -> None:
        self._future = self._gripper.grasp_async(0.0, self.speed, self.force, epsilon_outer=0.1)

    def is_moving(self) -> bool:
        return self._future is not None and not self._future.wait(0)

    def holding(self) -> bool:
        return bool(self._gripper.is_grasped)

    def width(self) -> float:
        return float(self._gripper.width)
