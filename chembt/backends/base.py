"""The hardware interface that skills talk to, implemented by the simulator and the real lab.

Skills never import the simulator or a driver: they get a :class:`Backend` and use its
arm, gripper, devices and camera. Every method returns at once (skills are ticked at the
control rate and must never block); motions and device changes progress as the backend
is stepped. The simulated twins (chembt.sim) and the real drivers (chembt.devices) are
subclasses of the same device classes, so a skill tested on the simulator runs unchanged
on the bench (PyLabRobot's pattern: one class per device, a simulated twin beside it).

What a backend reports is what a real robot would see: joint states, delayed and
quantised device readings, rendered or captured images. Ground truth is not here.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from chembt.motion.trajectory import Trajectory

EventSink = Callable[[dict], None]


@dataclass(frozen=True)
class Reading:
    """One reading from a device as the device reports it.

    ``stable`` is the device's own stability flag (a balance settling says False);
    ``status`` is "ok" or the device's state word ("overload", "underload", "error").
    ``stamp`` is the run clock's time at which the reading arrived.
    """

    value: float
    unit: str
    stable: bool = True
    stamp: float = 0.0
    status: str = "ok"


@dataclass(frozen=True)
class JointState:
    names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    stamp: float


@dataclass(frozen=True)
class Image:
    """A camera frame: RGB uint8 (H, W, 3) and when it was taken.

    A frame of a region of interest (:meth:`Camera.capture_region`) says where its
    top-left pixel lies in the full frame (``origin``, x then y).
    """

    rgb: np.ndarray
    stamp: float
    origin: tuple[int, int] = (0, 0)


@dataclass(frozen=True)
class CameraIntrinsics:
    width: int
    height: int
    K: np.ndarray  # 3x3
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))


class Clock(abc.ABC):
    """The run's time. Simulated clocks advance when the simulator steps; wall clocks don't wait."""

    @abc.abstractmethod
    def now(self) -> float:
        """Seconds since the run started."""


class _Emitter:
    """Devices report every command and reading to an optional sink (the run record)."""

    on_event: EventSink | None = None

    def _emit(self, kind: str, **fields) -> None:
        if self.on_event is not None:
            self.on_event({"kind": kind, "device": getattr(self, "device_id", type(self).__name__), **fields})


class Arm(_Emitter, abc.ABC):
    joint_names: tuple[str, ...]

    @abc.abstractmethod
    def joint_state(self) -> JointState: ...

    @abc.abstractmethod
    def follow(self, trajectory: Trajectory) -> None:
        """Start following a timed trajectory from its first sample; returns at once.

        The trajectory must start at the current configuration (within a small
        tolerance); a backend refuses one that does not.
        """

    @abc.abstractmethod
    def is_following(self) -> bool: ...

    @abc.abstractmethod
    def set_joint_velocities(self, velocities: np.ndarray) -> None:
        """Command joint velocities (rad/s), held until changed; zeros hold still."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Halt now: abandon any trajectory, zero velocity."""


class Gripper(_Emitter, abc.ABC):
    @abc.abstractmethod
    def open(self) -> None: ...

    @abc.abstractmethod
    def close(self) -> None:
        """Close on whatever is between the fingers; see ``holding`` once settled."""

    @abc.abstractmethod
    def is_moving(self) -> bool: ...

    @abc.abstractmethod
    def holding(self) -> bool:
        """True when the fingers stopped on an object (width above the closed width)."""

    @abc.abstractmethod
    def width(self) -> float:
        """Finger opening in metres, as the gripper measures it."""


class Hotplate(_Emitter, abc.ABC):
    """A hotplate-stirrer with a built-in scale (the IKA RET control-visc)."""

    device_id: str = "hotplate"
    max_temperature_c: float = 340.0

    @abc.abstractmethod
    def identify(self) -> str: ...

    @abc.abstractmethod
    def set_temperature(self, celsius: float) -> None: ...

    @abc.abstractmethod
    def start_heater(self) -> None: ...

    @abc.abstractmethod
    def stop_heater(self) -> None: ...

    @abc.abstractmethod
    def set_stir_speed(self, rpm: float) -> None: ...

    @abc.abstractmethod
    def start_stirrer(self) -> None: ...

    @abc.abstractmethod
    def stop_stirrer(self) -> None: ...

    @abc.abstractmethod
    def read_plate_temperature(self) -> Reading: ...

    @abc.abstractmethod
    def read_probe_temperature(self) -> Reading:
        """The external probe in the medium (what a heat step regulates on)."""

    @abc.abstractmethod
    def read_stir_speed(self) -> Reading: ...

    @abc.abstractmethod
    def read_weight(self) -> Reading:
        """The built-in scale: about 3 s late, 1 g resolution."""

    @abc.abstractmethod
    def tare(self) -> None: ...

    def safe_off(self) -> None:
        """Heater and stirrer off; used on every abort. Never raises."""
        for action in (self.stop_heater, self.stop_stirrer):
            try:
                action()
            except Exception:  # a dead link must not stop the other action
                pass


class Balance(_Emitter, abc.ABC):
    """A precision balance (the Sartorius Entris)."""

    device_id: str = "balance"

    @abc.abstractmethod
    def identify(self) -> str: ...

    @abc.abstractmethod
    def read(self) -> Reading:
        """The current reading, ``stable`` False while settling."""

    @abc.abstractmethod
    def tare(self) -> None: ...

    @abc.abstractmethod
    def zero(self) -> None: ...

    def safe_off(self) -> None:
        """A balance has nothing to switch off."""


class Camera(_Emitter, abc.ABC):
    @abc.abstractmethod
    def capture(self) -> Image: ...

    def capture_region(self, x0: int, y0: int, x1: int, y1: int) -> Image:
        """The pixels [y0, y1) x [x0, x1) of a frame (clipped to it), as a camera's ROI readout gives them.

        This crops a full frame; a camera that can read out (or render) only the region overrides it.
        """
        image = self.capture()
        h, w = image.rgb.shape[:2]
        x0, y0, x1, y1 = clip_region(x0, y0, x1, y1, w, h)
        return Image(image.rgb[y0:y1, x0:x1].copy(), image.stamp, (image.origin[0] + x0, image.origin[1] + y0))

    @abc.abstractmethod
    def intrinsics(self) -> CameraIntrinsics: ...

    @abc.abstractmethod
    def pose(self) -> np.ndarray:
        """The camera's pose in the world (4x4), from the arm's joint states and the hand-eye transform."""


def clip_region(x0: int, y0: int, x1: int, y1: int, width: int, height: int) -> tuple[int, int, int, int]:
    """A pixel region clipped to a width x height frame; an empty one is an error (the caller asked outside it)."""
    x0, y0 = max(int(x0), 0), max(int(y0), 0)
    x1, y1 = min(int(x1), width), min(int(y1), height)
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"camera: the region ({x0}, {y0})-({x1}, {y1}) lies outside the {width}x{height} frame")
    return x0, y0, x1, y1


class Backend(abc.ABC):
    """A lab the executive can run on: simulated or real."""

    arm: Arm
    gripper: Gripper
    camera: Camera
    devices: dict  # device id -> Hotplate | Balance
    clock: Clock
    control_period: float = 0.01  # seconds between ticks
    idle_period: float | None = None  # seconds between ticks while quiescent (None: always control_period)

    @abc.abstractmethod
    def step(self, dt: float) -> None:
        """Advance by ``dt``: the simulator integrates, real hardware paces the loop."""

    def quiescent(self) -> bool:
        """Nothing the control loop must follow closely is under way: no arm motion, no
        gripper motion, nothing held or in flight. The executive may then tick at ``idle_period``."""
        return False

    def hotplate(self) -> Hotplate:
        return self._one(Hotplate)

    def balance(self) -> Balance:
        return self._one(Balance)

    def _one(self, cls):
        found = [d for d in self.devices.values() if isinstance(d, cls)]
        if not found:
            from chembt.errors import DeviceError

            raise DeviceError(f"this lab has no {cls.__name__.lower()}")
        return found[0]

    def set_event_sink(self, sink: EventSink | None) -> None:
        """Send every device command and reading to ``sink`` (the run record)."""
        for part in (self.arm, self.gripper, self.camera, *self.devices.values()):
            part.on_event = sink

    def safe_stop(self) -> None:
        """On any abort: heaters and stirrers off, the arm halted. Never raises."""
        for device in self.devices.values():
            try:
                device.safe_off()
            except Exception:
                pass
        try:
            self.arm.stop()
        except Exception:
            pass

    def close(self) -> None:
        """Release the backend's resources (simulator, serial ports)."""
