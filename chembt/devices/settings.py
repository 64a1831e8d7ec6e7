"""A serial port's settings, as a device's menu sets them and the lab layout gives them (``devices.<id>.serial``).

Here, with the drivers, so that drivers and emulators need nothing from the layout reader
(chembt.world.layout reads the settings into this class).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class SerialSettings:
    baudrate: int = 9600
    bytesize: int = 7
    parity: str = "E"
    stopbits: int = 1
    timeout_s: float = 1.0
