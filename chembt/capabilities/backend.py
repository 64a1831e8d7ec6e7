"""A lab the executive can run on: its arm, gripper, camera, devices and clock, simulated or real.

Skills never import the simulator or a driver: they get a :class:`Backend` and use its
parts through their capabilities. Every method returns at once (skills are ticked at the
control rate and must never block); motions and device changes progress as the backend is
stepped. What a backend reports is what a real robot would see: joint states, delayed and
quantised device readings, rendered or captured images. Ground truth is not here.
"""

from __future__ import annotations

import abc
import warnings

from chembt.capabilities.protocols import Arm, Camera, Gripper, Scale, TemperatureController
from chembt.capabilities.types import Clock, EventSink, StopFailure
from chembt.errors import DeviceError


class Backend(abc.ABC):
    """A lab the executive can run on: simulated or real."""

    arm: Arm
    gripper: Gripper
    camera: Camera
    devices: dict  # device id -> a device implementing some of TemperatureController, Stirrer, Scale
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

    def with_capability(self, capability) -> list:
        """The devices that implement ``capability`` (a protocol class), in the layout's order."""
        return [d for d in self.devices.values() if isinstance(d, capability)]

    def hotplate(self):
        """Deprecated: the lab's first hotplate."""
        warnings.warn(
            "Backend.hotplate() is deprecated: use context.temperature_controller_for(vessel) or "
            "context.stirrer_for(vessel) in a skill, or backend.with_capability(TemperatureController)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.first(TemperatureController, "hotplate")

    def balance(self):
        """Deprecated: the lab's finest scale that is not part of a hotplate."""
        warnings.warn(
            "Backend.balance() is deprecated: use context.scale_under(vessel) in a skill, or "
            "backend.with_capability(Scale)",
            DeprecationWarning,
            stacklevel=2,
        )
        found = [d for d in self.with_capability(Scale) if not isinstance(d, TemperatureController)]
        if not found:
            raise DeviceError("this lab has no balance")
        return min(found, key=lambda d: d.resolution_g)

    def first(self, capability, what: str):
        """The first device with ``capability``, or a DeviceError saying the lab has no ``what``."""
        found = self.with_capability(capability)
        if not found:
            raise DeviceError(f"this lab has no {what}")
        return found[0]

    def set_event_sink(self, sink: EventSink | None) -> None:
        """Send every device command and reading to ``sink`` (the run record)."""
        for part in (self.arm, self.gripper, self.camera, *self.devices.values()):
            part.on_event = sink

    def safe_stop(self) -> list[StopFailure]:
        """On any abort: heaters and stirrers off, the arm halted. Never raises: returns every
        stop command that failed (empty when all went through), so the caller can say which
        part may still be on."""
        failures = stop_devices(self.devices)
        failures += stop_part("arm", "arm", self.arm, "moving")
        return failures

    def close(self) -> None:  # noqa: B027 -- optional hook: a backend without resources keeps this no-op
        """Release the backend's resources (simulator, serial ports)."""


def stop_devices(devices: dict) -> list[StopFailure]:
    """``safe_off`` on every device; a device whose safe_off itself raises is reported too."""
    failures: list[StopFailure] = []
    for device_id, device in devices.items():
        try:
            failures += device.safe_off() or []
        except Exception as exc:  # reported, not raised: every other device must still be stopped
            failures.append(
                StopFailure(
                    getattr(device, "label", "device"),
                    device_id,
                    "on",
                    f"{type(exc).__name__}: {exc}",
                    getattr(device, "port", None),
                )
            )
    return failures


def stop_part(label: str, part_id: str, part, what: str) -> list[StopFailure]:
    """``part.stop()`` (an arm, a servo), its failure reported; nothing when there is no part."""
    if part is None:
        return []
    try:
        part.stop()
    except Exception as exc:  # the part may be what failed; reported, never raised
        return [StopFailure(label, part_id, what, f"{type(exc).__name__}: {exc}", getattr(part, "port", None))]
    return []
