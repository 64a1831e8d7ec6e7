"""Compatibility: the hardware interface now lives in :mod:`chembt.capabilities`.

Everything that was defined here is re-exported from there. The two device classes of old,
``Hotplate`` and ``Balance``, still work (to subclass, and in ``isinstance``) but warn:
a device is now the set of capabilities it implements (TemperatureController, Stirrer,
Scale), and a skill asks for a capability through its SkillContext.
"""

from __future__ import annotations

import abc
import warnings

from chembt.capabilities import (
    Arm,
    Backend,
    Camera,
    CameraIntrinsics,
    Clock,
    Device,
    Emitter,
    EventSink,
    Gripper,
    Image,
    JointState,
    Reading,
    Scale,
    Stirrer,
    StopFailure,
    TemperatureController,
    clip_region,
)

_Emitter = Emitter  # the old private name, used by plugins' fakes


class _AnyOf(type(Scale)):  # type: ignore[misc]  # the protocols' metaclass (typing._ProtocolMeta) has no public name
    """``isinstance`` of an old device class holds for any device with its capabilities."""

    def __instancecheck__(cls, obj) -> bool:
        if super().__instancecheck__(obj):
            return True
        has = all(isinstance(obj, c) for c in cls._capabilities)
        return has and not any(isinstance(obj, c) for c in cls._not)


class _Hotplate(Device, TemperatureController, Stirrer, Scale, metaclass=_AnyOf):
    """A hotplate-stirrer with a built-in scale (the IKA RET control-visc): all three capabilities."""

    _capabilities = (TemperatureController, Stirrer, Scale)
    _not = ()
    device_id: str = "hotplate"
    label = "hotplate"
    max_temperature_c: float = 340.0
    resolution_g = 1.0
    profile = "ika"


class _Balance(Device, Scale, metaclass=_AnyOf):
    """A precision balance (the Sartorius Entris): a Scale with ``read`` and ``zero``."""

    _capabilities = (Scale,)
    _not = (TemperatureController,)
    device_id: str = "balance"
    label = "balance"
    resolution_g = 0.01
    profile = "balance"

    @abc.abstractmethod
    def read(self) -> Reading: ...

    @abc.abstractmethod
    def zero(self) -> None: ...

    def read_weight(self) -> Reading:
        return self.read()


_DEPRECATED = {
    "Hotplate": (_Hotplate, "implement chembt.capabilities.TemperatureController, Stirrer and Scale"),
    "Balance": (_Balance, "implement chembt.capabilities.Scale"),
}


def __getattr__(name: str):
    if name in _DEPRECATED:
        cls, instead = _DEPRECATED[name]
        warnings.warn(
            f"chembt.backends.base.{name} is deprecated: {instead} (skills: ask the SkillContext, "
            "e.g. context.scale_under(vessel))",
            DeprecationWarning,
            stacklevel=2,
        )
        return cls
    raise AttributeError(f"module 'chembt.backends.base' has no attribute {name!r}")


__all__ = [
    "Arm",
    "Backend",
    "Camera",
    "CameraIntrinsics",
    "Clock",
    "Device",
    "EventSink",
    "Gripper",
    "Image",
    "JointState",
    "Reading",
    "Scale",
    "Stirrer",
    "StopFailure",
    "TemperatureController",
    "clip_region",
]
