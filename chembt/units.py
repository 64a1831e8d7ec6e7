"""Quantities with units, normalised to chembt's standard units.

One grammar serves XDL attributes and lab layouts: a number, at most one space, a unit
(``10 mL``, ``10mL``, ``60°C``, ``2h``, ``1.5 eq.``); a bare number is taken in the
standard unit of its kind. Standard units: mL, g, °C, s, mbar, rpm, mmol, m (lengths),
rad (angles), rad/s, Hz, fractions (``2 %`` is 0.02) and rad/s/g (a pouring controller's gain).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

# kind -> standard unit name (what values are normalised to)
STANDARD_UNITS = {
    "volume": "mL",
    "mass": "g",
    "temperature": "°C",
    "time": "s",
    "pressure": "mbar",
    "speed": "rpm",
    "amount": "mmol",
    "equivalents": "eq",
    "length": "m",
    "angle": "rad",
    "angular_velocity": "rad/s",
    "frequency": "Hz",
    "fraction": "",  # dimensionless: a bare number is a fraction, "2 %" is 0.02
    "angular_velocity_per_mass": "rad/s/g",  # a controller's gain: wrist speed per gram of error
}

# unit text -> (kind, factor to standard, offset added after the factor)
_UNITS: dict[str, tuple[str, float, float]] = {}


def _add(kind: str, names: str, factor: float, offset: float = 0.0) -> None:
    for name in names.split():
        _UNITS[name] = (kind, factor, offset)


_add("volume", "l L litre litres liter liters", 1000.0)
_add("volume", "ml mL cm3 cc millilitre millilitres milliliter milliliters", 1.0)
_add("volume", "cl cL", 10.0)
_add("volume", "dl dL", 100.0)
_add("volume", "ul uL μL µL μl µl", 1e-3)
_add("mass", "kg kilogram kilograms", 1000.0)
_add("mass", "g gram grams", 1.0)
_add("mass", "mg milligram milligrams", 1e-3)
_add("mass", "ug μg µg", 1e-6)
_add("temperature", "°C C degC", 1.0)
_add("temperature", "K", 1.0, -273.15)
_add("time", "days day", 86400.0)
_add("time", "h hr hrs hour hours", 3600.0)
_add("time", "m min mins minute minutes", 60.0)
_add("time", "s sec secs second seconds", 1.0)
_add("pressure", "mbar", 1.0)
_add("pressure", "bar", 1000.0)
_add("pressure", "torr Torr mmHg mmhg", 1.333224)
_add("pressure", "atm", 1013.25)
_add("pressure", "Pa pa", 0.01)
_add("pressure", "kPa", 10.0)
_add("speed", "rpm RPM", 1.0)
_add("amount", "mol", 1000.0)
_add("amount", "mmol", 1.0)
_add("amount", "umol μmol µmol", 1e-3)
_add("equivalents", "eq eq. equiv equivalents", 1.0)
_add("length", "km", 1000.0)
_add("length", "mm", 1e-3)
_add("length", "cm", 1e-2)
_add("angle", "rad", 1.0)
_add("angle", "deg °", math.pi / 180.0)
_add("angular_velocity", "rad/s", 1.0)
_add("angular_velocity", "deg/s °/s", math.pi / 180.0)
_add("frequency", "Hz hz", 1.0)
_add("fraction", "%", 0.01)
_add("angular_velocity_per_mass", "rad/s/g", 1.0)

# Fahrenheit needs its own affine map: (F - 32) * 5/9
_FAHRENHEIT = ("F", "°F", "degF")

# 'm' is minutes in XDL; metres are spelt out for layouts only.
_LENGTH_ONLY = {"m": ("length", 1.0, 0.0), "metre": ("length", 1.0, 0.0), "meter": ("length", 1.0, 0.0)}

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_PATTERN = re.compile(rf"^\s*({_NUMBER})\s?([^\s\d][^\s]*)?\s*$")


class UnitError(ValueError):
    """A value that does not read as a quantity of the expected kind."""


@dataclass(frozen=True)
class Quantity:
    """A value in the standard unit of its kind."""

    value: float
    kind: str

    @property
    def unit(self) -> str:
        return STANDARD_UNITS[self.kind]

    def __str__(self) -> str:
        return f"{self.value:g} {self.unit}"


def example(kind: str) -> str:
    """An example of the expected form, for error messages."""
    return {
        "volume": '"10 mL"',
        "mass": '"5 g"',
        "temperature": '"60 °C"',
        "time": '"20 min"',
        "pressure": '"500 mbar"',
        "speed": '"400 rpm"',
        "amount": '"2 mmol"',
        "equivalents": '"1.5 eq"',
        "length": '"35 mm"',
        "angle": '"5 deg"',
        "angular_velocity": '"0.5 rad/s"',
        "frequency": '"8 Hz"',
        "fraction": '"2 %" or 0.02',
        "angular_velocity_per_mass": '"0.004 rad/s/g"',
    }[kind]


def parse_quantity(text: str | float | int, kind: str) -> Quantity:
    """Read ``text`` as a quantity of ``kind`` (a key of STANDARD_UNITS).

    Raises UnitError with the expected form when the text is not such a quantity.
    """
    if kind not in STANDARD_UNITS:
        raise KeyError(kind)
    if isinstance(text, bool):
        raise UnitError(f"expected a {kind} such as {example(kind)}, got {text!r}")
    if isinstance(text, (int, float)):
        value = float(text)
        if not math.isfinite(value):
            raise UnitError(f"expected a finite {kind}, got {text!r}")
        return Quantity(value, kind)
    match = _PATTERN.match(str(text))
    if not match:
        raise UnitError(f"expected a {kind} such as {example(kind)}, got {text!r}")
    value = float(match.group(1))
    unit = match.group(2)
    if not math.isfinite(value):
        raise UnitError(f"expected a finite {kind}, got {text!r}")
    if unit is None:
        return Quantity(value, kind)
    if kind == "temperature" and unit in _FAHRENHEIT:
        return Quantity((value - 32.0) * 5.0 / 9.0, kind)
    entry = _LENGTH_ONLY.get(unit) if kind == "length" else None
    entry = entry or _UNITS.get(unit)
    if entry is None or entry[0] != kind:
        raise UnitError(f"expected a {kind} such as {example(kind)}, got {text!r} (unit {unit!r} is not a {kind} unit)")
    _, factor, offset = entry
    return Quantity(value * factor + offset, kind)


def kind_of(text: str) -> str | None:
    """The kind of quantity ``text`` spells, or None for a bare number or no quantity."""
    match = _PATTERN.match(str(text))
    if not match or match.group(2) is None:
        return None
    unit = match.group(2)
    if unit in _FAHRENHEIT:
        return "temperature"
    entry = _UNITS.get(unit)
    return entry[0] if entry else None
