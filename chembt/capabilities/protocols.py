"""What a lab's parts can do, one small interface per capability (PyLabRobot's composed backends).

A device is the set of capabilities it implements: the IKA RET control-visc is a
:class:`TemperatureController`, a :class:`Stirrer` and a :class:`Scale`; the Sartorius
Entris is a :class:`Scale`. A skill asks for a capability ("the scale under this vessel",
``SkillContext.scale_under``), never for a device model, so the same skill weighs on the
IKA's built-in scale or on the balance, and a new device brings its capabilities with it.

The capability interfaces are ``typing.Protocol``s: a plugin's device that has the methods is
one (``isinstance`` checks them), and a class that names them as bases must implement every
abstract method. :class:`Device` is what every device shares (an id, the event sink,
``identify``, ``safe_off``). Arm, gripper and camera stay abstract base classes.
"""

from __future__ import annotations

import abc
from typing import Protocol, runtime_checkable

import numpy as np

from chembt.capabilities.types import (
    CameraIntrinsics,
    EventSink,
    Image,
    JointState,
    Reading,
    StopFailure,
    TimedTrajectory,
    clip_region,
)


class Emitter:
    """Parts report every command and reading to an optional sink (the run record)."""

    on_event: EventSink | None = None

    def _emit(self, kind: str, **fields) -> None:
        if self.on_event is not None:
            self.on_event({"kind": kind, "device": getattr(self, "device_id", type(self).__name__), **fields})


class Arm(Emitter, abc.ABC):
    joint_names: tuple[str, ...]

    @abc.abstractmethod
    def joint_state(self) -> JointState: ...

    @abc.abstractmethod
    def follow(self, trajectory: TimedTrajectory) -> None:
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


class Gripper(Emitter, abc.ABC):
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


class Camera(Emitter, abc.ABC):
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


@runtime_checkable
class TemperatureController(Protocol):
    """Heats a medium to a setpoint, regulated on a probe in it (or on the heating plate)."""

    device_id: str
    max_temperature_c: float

    @abc.abstractmethod
    def set_temperature(self, celsius: float) -> None: ...

    @abc.abstractmethod
    def start_heater(self) -> None: ...

    @abc.abstractmethod
    def stop_heater(self) -> None: ...

    @abc.abstractmethod
    def read_probe_temperature(self) -> Reading:
        """The probe in the medium (what a heat step regulates on)."""

    @abc.abstractmethod
    def read_plate_temperature(self) -> Reading:
        """The heating element itself."""


@runtime_checkable
class Stirrer(Protocol):
    """Turns a stir bar in the vessel standing on it."""

    device_id: str

    @abc.abstractmethod
    def set_stir_speed(self, rpm: float) -> None: ...

    @abc.abstractmethod
    def start_stirrer(self) -> None: ...

    @abc.abstractmethod
    def stop_stirrer(self) -> None: ...

    @abc.abstractmethod
    def read_stir_speed(self) -> Reading: ...


@runtime_checkable
class Scale(Protocol):
    """Weighs what stands on it.

    ``resolution_g`` is its display step; ``profile`` names the timing the pouring controller
    assumes for it (``chembt.control.ScaleProfile.for_device``: "ika", about 3 s late at 1 g,
    or "balance", a fraction of a second late at 0.01 g).
    """

    device_id: str
    resolution_g: float
    profile: str

    @abc.abstractmethod
    def read_weight(self) -> Reading:
        """The current weight, ``stable`` False while settling, ``status`` for overload and errors."""

    @abc.abstractmethod
    def tare(self) -> None: ...


# what an abort stops, per capability: the command and what the device may still be doing if it fails
_STOPS = ((TemperatureController, "stop_heater", "heating"), (Stirrer, "stop_stirrer", "stirring"))


def stop_everything(device) -> list[StopFailure]:
    """Switch off every capability of ``device`` that can be on; each stop is tried even when
    another failed, and each failure is reported (nothing is swallowed)."""
    failures = []
    for capability, command, what in _STOPS:
        if isinstance(device, capability):
            try:
                getattr(device, command)()
            except Exception as exc:  # any failure is reported, never raised: the other stops must still run
                failures.append(
                    StopFailure(
                        getattr(device, "label", "device"),
                        device.device_id,
                        what,
                        f"{type(exc).__name__}: {exc}",
                        getattr(device, "port", None),
                    )
                )
    return failures


class Device(Emitter, abc.ABC):
    """What every lab device shares: an id, the event sink, its identity, and ``safe_off``.

    ``label`` is what the device is in a message ("hotplate", "balance"); ``port`` where it is
    connected (None for a simulated twin).
    """

    device_id: str = "device"
    label: str = "device"
    port: str | None = None

    @abc.abstractmethod
    def identify(self) -> str: ...

    def safe_off(self) -> list[StopFailure]:
        """Heater and stirrer off (whatever it has); used on every abort. Never raises: it
        returns the stops that failed, so the caller can say what may still be on."""
        return stop_everything(self)
