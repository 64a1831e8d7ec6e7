"""panda8 on the bench: joints 1-7 through franky, joint 8 through the Dynamixel wrist servo.

:class:`Panda8Arm` joins an :class:`~chembt.capabilities.Arm` for the first 7 joints (a
:class:`chembt.devices.franka.FrankyArm`) and a :class:`chembt.devices.dynamixel.WristServo`.
A stop halts the servo with its torque on, so a held vessel is not dropped or tipped.
"""

from __future__ import annotations

import numpy as np

from chembt.capabilities import Arm, Clock, JointState, TimedTrajectory
from chembt.errors import ChembtError, DeviceError
from chembt.motion.trajectory import Trajectory


class Panda8Arm(Arm):
    """panda8 on the bench: joints 1-7 through ``arm7`` (franky), joint 8 through the servo.

    ``follow`` starts both at once on the same clock: franky gets the first 7 columns, the
    servo streams the 8th as goal positions (:meth:`WristServo.follow`); the motion lasts
    until both are done. ``set_joint_velocities`` sends the 8th velocity to the servo in
    velocity mode. A servo failure while following stops the arm too and is raised here.
    """

    def __init__(self, arm7: Arm, servo, clock: Clock, joint_names):
        self.device_id = "arm"
        self.arm7, self.servo, self._clock = arm7, servo, clock
        self.joint_names = tuple(joint_names)
        if len(self.joint_names) != 8:
            raise ValueError(f"Panda8Arm needs 8 joint names, got {self.joint_names}")

    def joint_state(self) -> JointState:
        state = self.arm7.joint_state()
        q8, v8, _ = self.servo.joint_state()
        return JointState(
            self.joint_names,
            np.append(np.asarray(state.positions, float)[:7], q8),
            np.append(np.asarray(state.velocities, float)[:7], v8),
            self._clock.now(),
        )

    def follow(self, trajectory: TimedTrajectory) -> None:
        if tuple(trajectory.joint_names) != self.joint_names:
            raise DeviceError(f"arm: trajectory joints {trajectory.joint_names} are not {self.joint_names}")
        q8 = self.servo.joint_state()[0]
        if abs(float(trajectory.positions[0, 7]) - q8) > 0.01:
            raise DeviceError(
                f"arm: the trajectory starts servo_joint at {trajectory.positions[0, 7]:.3f} rad, "
                f"the servo is at {q8:.3f} rad (> 0.01 rad)"
            )
        arm_part = Trajectory(
            list(self.joint_names[:7]),
            trajectory.dt,
            trajectory.positions[:, :7],
            trajectory.velocities[:, :7],
            dict(trajectory.meta),
        )
        times = np.arange(len(trajectory.positions)) * trajectory.dt
        self.servo.prepare_follow(trajectory.positions[:, 7])  # any mode change before the arm moves
        self.arm7.follow(arm_part)
        try:
            self.servo.follow(times, trajectory.positions[:, 7], start=self._clock.now())
        except ChembtError:
            self.arm7.stop()
            raise

    def _servo_failed(self) -> None:
        error = self.servo.stream_error
        if error is not None:
            self.servo.stream_error = None
            self.arm7.stop()
            raise DeviceError(f"arm: servo_joint stopped following, the arm was stopped: {error}")

    def is_following(self) -> bool:
        following = self.servo.is_following()
        self._servo_failed()
        return bool(self.arm7.is_following()) or following

    def set_joint_velocities(self, velocities: np.ndarray) -> None:
        velocities = np.asarray(velocities, float)
        if velocities.shape != (8,):
            raise DeviceError(f"arm: panda8 takes 8 joint velocities, got shape {velocities.shape}")
        self.servo.set_velocity(float(velocities[7]))
        self.arm7.set_joint_velocities(velocities[:7])

    def stop(self) -> None:
        try:
            self.servo.stop()
        finally:
            self.arm7.stop()
