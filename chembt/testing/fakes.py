"""An in-memory lab implementing chembt.capabilities, for unit tests of tree logic.

Not a simulator and never used by ``chembt run``: no physics, no pouring, no images
worth looking at. It exists so that the executive's own behaviour (ticking, decorators,
halting, recording) and a skill's control flow can be tested in milliseconds, with
faults injected on purpose. Anything about physics belongs on the real simulator (the
``sim_backend`` fixture).
"""

from __future__ import annotations

import numpy as np

from chembt import capabilities as base
from chembt.errors import DeviceError
from chembt.motion.trajectory import Trajectory

PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


class FakeClock(base.Clock):
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


class FakeArm(base.Arm):
    """Follows a trajectory exactly, sample by sample, on the backend clock."""

    def __init__(self, clock: FakeClock, joint_names=PANDA_JOINTS, q0=None):
        self.clock = clock
        self.joint_names = tuple(joint_names)
        self.q = np.zeros(len(self.joint_names)) if q0 is None else np.asarray(q0, float).copy()
        self.v = np.zeros_like(self.q)
        self.trajectory: base.TimedTrajectory | None = None
        self.t0 = 0.0
        self.stopped = 0
        self.drift = np.zeros_like(self.q)  # inject a tracking error (rad per second)

    def joint_state(self) -> base.JointState:
        return base.JointState(self.joint_names, self.q.copy(), self.v.copy(), self.clock.now())

    def follow(self, trajectory: base.TimedTrajectory) -> None:
        if np.max(np.abs(trajectory.positions[0] - self.q)) > 1e-3:
            raise DeviceError("arm: trajectory does not start at the current configuration")
        self.trajectory = trajectory
        self.t0 = self.clock.now()
        self._emit("command", command="follow", samples=len(trajectory))

    def is_following(self) -> bool:
        return self.trajectory is not None

    def set_joint_velocities(self, velocities) -> None:
        self.trajectory = None
        self.v = np.asarray(velocities, float).copy()

    def stop(self) -> None:
        self.trajectory = None
        self.v[:] = 0.0
        self.stopped += 1
        self._emit("command", command="stop")

    def step(self, dt: float) -> None:
        if self.trajectory is not None:
            t = self.clock.now() - self.t0
            self.q = self.trajectory.sample(t) + self.drift * t
            if t >= self.trajectory.duration:
                self.trajectory = None
                self.v[:] = 0.0
        else:
            self.q = self.q + self.v * dt


class FakeGripper(base.Gripper):
    def __init__(self, clock: FakeClock, object_between: bool = True):
        self.clock = clock
        self.object_between = object_between
        self.closed = False
        self._moving_until = 0.0
        self._width = 0.08

    def open(self) -> None:
        self.closed = False
        self._moving_until = self.clock.now() + 0.5
        self._width = 0.08
        self._emit("command", command="open")

    def close(self) -> None:
        self.closed = True
        self._moving_until = self.clock.now() + 0.5
        self._width = 0.06 if self.object_between else 0.0
        self._emit("command", command="close")

    def is_moving(self) -> bool:
        return self.clock.now() < self._moving_until

    def holding(self) -> bool:
        return self.closed and self.object_between and not self.is_moving()

    def width(self) -> float:
        return self._width


class FakeHotplate(base.Device, base.TemperatureController, base.Stirrer, base.Scale):
    """First-order temperature towards the setpoint while heating; speed follows at once."""

    label = "hotplate"
    resolution_g = 1.0
    profile = "ika"
    max_temperature_c = 340.0

    def __init__(self, clock: FakeClock, device_id: str = "hotplate", tau_s: float = 30.0):
        self.clock = clock
        self.device_id = device_id
        self.tau_s = tau_s
        self.temperature = 22.0
        self.setpoint = 22.0
        self.heating = False
        self.speed_setpoint = 0.0
        self.stirring = False
        self.weight = 0.0
        self.offset = 0.0
        self.fail_reads = False

    def identify(self) -> str:
        return "FAKE HOTPLATE"

    def set_temperature(self, celsius: float) -> None:
        self.setpoint = float(celsius)
        self._emit("command", command="set_temperature", value=celsius)

    def start_heater(self) -> None:
        self.heating = True
        self._emit("command", command="start_heater")

    def stop_heater(self) -> None:
        self.heating = False
        self._emit("command", command="stop_heater")

    def set_stir_speed(self, rpm: float) -> None:
        self.speed_setpoint = float(rpm)
        self._emit("command", command="set_stir_speed", value=rpm)

    def start_stirrer(self) -> None:
        self.stirring = True
        self._emit("command", command="start_stirrer")

    def stop_stirrer(self) -> None:
        self.stirring = False
        self._emit("command", command="stop_stirrer")

    def _reading(self, what: str, value: float, unit: str) -> base.Reading:
        if self.fail_reads:
            raise DeviceError(f"{self.device_id} (port fake): no reply to {what}")
        reading = base.Reading(value, unit, True, self.clock.now())
        self._emit("reading", quantity=what, value=value, unit=unit)
        return reading

    def read_plate_temperature(self) -> base.Reading:
        return self._reading("plate_temperature", self.temperature, "°C")

    def read_probe_temperature(self) -> base.Reading:
        return self._reading("probe_temperature", round(self.temperature, 1), "°C")

    def read_stir_speed(self) -> base.Reading:
        return self._reading("stir_speed", self.speed_setpoint if self.stirring else 0.0, "rpm")

    def read_weight(self) -> base.Reading:
        return self._reading("weight", float(round(self.weight - self.offset)), "g")

    def tare(self) -> None:
        self.offset = self.weight
        self._emit("command", command="tare")

    def step(self, dt: float) -> None:
        target = self.setpoint if self.heating else 22.0
        self.temperature += (target - self.temperature) * min(1.0, dt / self.tau_s)


class FakeBalance(base.Device, base.Scale):
    label = "balance"
    resolution_g = 0.01
    profile = "balance"

    def __init__(self, clock: FakeClock, device_id: str = "balance"):
        self.clock = clock
        self.device_id = device_id
        self.weight = 0.0
        self.offset = 0.0
        self.settle_until = 0.0

    def identify(self) -> str:
        return "FAKE BALANCE"

    def read(self) -> base.Reading:
        stable = self.clock.now() >= self.settle_until
        reading = base.Reading(round(self.weight - self.offset, 2), "g", stable, self.clock.now())
        self._emit("reading", quantity="weight", value=reading.value, unit="g", stable=stable)
        return reading

    def read_weight(self) -> base.Reading:
        return self.read()

    def tare(self) -> None:
        self.offset = self.weight
        self.settle_until = self.clock.now() + 1.0
        self._emit("command", command="tare")

    def zero(self) -> None:
        self.tare()


class FakeCamera(base.Camera):
    def __init__(self, clock: FakeClock):
        self.clock = clock

    def capture(self) -> base.Image:
        return base.Image(np.zeros((48, 64, 3), np.uint8), self.clock.now())

    def intrinsics(self) -> base.CameraIntrinsics:
        return base.CameraIntrinsics(64, 48, np.array([[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]]))

    def pose(self) -> np.ndarray:
        return np.eye(4)


class FakeBackend(base.Backend):
    """An arm, a gripper, a camera, a hotplate and a balance, all in memory."""

    def __init__(self, control_period: float = 0.01, object_between: bool = True):
        self.clock: FakeClock = FakeClock()
        self.control_period = control_period
        self.arm: FakeArm = FakeArm(self.clock)
        self.gripper = FakeGripper(self.clock, object_between)
        self.camera = FakeCamera(self.clock)
        self.devices = {"hotplate": FakeHotplate(self.clock), "balance": FakeBalance(self.clock)}
        self.steps = 0
        self.safe_stops = 0
        self.fault_at: float | None = None  # raise DeviceError from step() from this time on

    def step(self, dt: float) -> None:
        if self.fault_at is not None and self.clock.t >= self.fault_at:
            raise DeviceError("hotplate (port fake): link lost")
        self.clock.t = round(self.clock.t + dt, 9)
        self.steps += 1
        self.arm.step(dt)
        for device in self.devices.values():
            if hasattr(device, "step"):
                device.step(dt)

    def safe_stop(self) -> list[base.StopFailure]:
        self.safe_stops += 1
        return super().safe_stop()


def line_trajectory(start, goal, duration: float = 1.0, dt: float = 0.01, joint_names=PANDA_JOINTS) -> Trajectory:
    """A straight joint-space trajectory (test data, not a planned motion)."""
    n = max(2, int(round(duration / dt)) + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    positions = (1 - s) * np.asarray(start, float) + s * np.asarray(goal, float)
    return Trajectory(list(joint_names), dt, positions)


# -- scripted skills: test doubles for tree logic ------------------------------------------
import py_trees as _py_trees  # noqa: E402

from chembt.bt.skill import Param, Skill, SkillManifest, result_port  # noqa: E402

_STATUS = {
    "R": _py_trees.common.Status.RUNNING,
    "S": _py_trees.common.Status.SUCCESS,
    "F": _py_trees.common.Status.FAILURE,
}


class ScriptedSkill(Skill):
    """Returns the statuses of ``script`` one tick after another (space-separated "R", "S", "F"; "!" raises a
    DeviceError, "^C" a KeyboardInterrupt); the script carries on across runs, so a Retry or a
    loop sees attempt after attempt. ``replans`` counts the replan calls it accepted."""

    manifest = SkillManifest(
        name="scripted",
        description="a test double following a script of statuses",
        parameters={
            "script": Param("text", "space-separated statuses one tick after another, e.g. 'R R F R S'"),
            "sensing": Param("bool", "counts as a sensing skill", default=True),
        },
        requires=("camera",),
        outputs={"scripted_ticks": result_port("scripted_ticks", int)},
    )

    def __init__(self, name, args=None, context=None, trajectory=None, remap=None):
        super().__init__(name, args, context, trajectory, remap=remap)
        self.steps = self.args["script"].split()
        self.position = 0
        self.replans = 0
        self.terminated: list[str] = []

    def update(self):
        token = self.steps[min(self.position, len(self.steps) - 1)]
        self.position += 1
        self.result("scripted_ticks", self.position)
        if token == "!":
            raise DeviceError("scripted device (port fake): no reply")
        if token == "^C":
            raise KeyboardInterrupt
        self.feedback_message = f"step {self.position}: {token}"
        return _STATUS[token]

    def replan(self, reason: str = "") -> bool:
        self.replans += 1
        return True

    def terminate(self, new_status) -> None:
        self.terminated.append(new_status.name)
