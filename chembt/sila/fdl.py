"""The feature definitions chembt serves, loaded from the FDL files shipped in chembt/sila/features.

``org.silastandard/examples/TemperatureController/v1`` is the SiLA 2 standard's temperature
control feature; the others are chembt's own (``org.chembt/devices/...``), for what the
standard's collection has no feature for: the heater's setpoint and its two sensors, stirring,
weighing with the stable flag, the IKA's watchdog, and which device (and port) a server drives.
"""

from __future__ import annotations

from pathlib import Path

from sila2.framework import Feature

FEATURES_DIR = Path(__file__).parent / "features"

STANDARD = ("TemperatureController",)
CHEMBT = ("DeviceIdentity", "HeaterControl", "Stirrer", "Weighing", "Watchdog")


def fdl_path(name: str) -> Path:
    return FEATURES_DIR / f"{name}-v1_0.sila.xml"


def feature(name: str) -> Feature:
    """A new Feature for ``name`` (each server its own: the server binds it to its binary-transfer handler)."""
    return Feature(fdl_path(name).read_text(encoding="utf-8"))
