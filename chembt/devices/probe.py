"""Identify a device and read everything it reports: ``chembt devices probe`` and the real backend's preflight."""

from __future__ import annotations

import math

from chembt.devices import open_driver


def _reading(reading) -> dict:
    value = None if math.isnan(reading.value) else reading.value
    return {"value": value, "unit": reading.unit, "stable": reading.stable, "status": reading.status}


def probe(driver_name: str, port: str, settings) -> dict:
    """Identify the device on ``port`` and read everything it reports, as plain JSON data."""
    driver = open_driver(driver_name, port, settings=settings)
    try:
        result = {"driver": driver_name, "port": port, "identity": driver.identify()}
        if driver_name == "ika":
            result["readings"] = {
                "probe_temperature": _reading(driver.read_probe_temperature()),
                "plate_temperature": _reading(driver.read_plate_temperature()),
                "stir_speed": _reading(driver.read_stir_speed()),
                "weight": _reading(driver.read_weight()),
            }
            result["setpoints"] = driver.read_setpoints()
        else:
            result["readings"] = {"weight": _reading(driver.read())}
        return result
    finally:
        driver.close()
