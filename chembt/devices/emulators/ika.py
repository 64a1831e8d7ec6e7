"""A byte-exact IKA RET control-visc: NAMUR in, NAMUR out, a Hotplate model behind it.

The emulator is the device's firmware: it keeps the setpoints it was sent, runs the
watchdog on its own clock, refuses START after a mode-1 watchdog trip until RESET, and is
silent on commands it does not know (or parameters out of range), as the real one is. The
physics is the model's: a standalone one or the simulator's twin.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol

from chembt.capabilities import Scale, Stirrer, TemperatureController
from chembt.devices import namur


class NamurDevice(TemperatureController, Stirrer, Scale, Protocol):
    """What the NAMUR emulator serves: a RET control-visc's three capabilities (a standalone model or a twin)."""


class NamurEmulator:
    """Turns received bytes into replies for one IKA hotplate model."""

    protocol = "namur"

    def __init__(
        self,
        device: NamurDevice,
        name: str = "IKARET",
        version: str = "1102",
        space_before_crlf: bool = True,
        clock: Callable[[], float] | None = None,
        lock: threading.Lock | None = None,
        settings=None,
    ):
        self.device = device
        self.settings = settings or namur.SETTINGS  # the pty server answers only at this speed
        self.name, self.version = name, version
        self.space = space_before_crlf
        self.clock = clock or time.monotonic
        self.lock = lock or threading.Lock()
        self.setpoints = {namur.PROBE: 25.0, namur.PLATE: 25.0, namur.SPEED: 0.0}
        self.safe_values = {"temperature": 25.0, "speed": 0.0}
        self.watchdog_mode = 0
        self.watchdog_s = 0.0
        self.watchdog_tripped = False
        self.scale_on = False
        self.tare_done = False
        self.last_command_at = self.clock()
        self.model_error: Exception | None = None  # the last exception the device model raised
        self._buffer = bytearray()

    # --- framing -----------------------------------------------------------------------

    def receive(self, data: bytes, arrives=None) -> list[tuple[str, bytes | None]]:
        """Every complete line in ``data`` (with what came before) -> (command name, reply or None).

        ``arrives(name)`` False means the command was lost on the way (fault injection).
        """
        self._buffer += data
        out: list[tuple[str, bytes | None]] = []
        while True:
            ends = [i for i in (self._buffer.find(b"\n"), self._buffer.find(b"\r")) if i >= 0]
            if not ends:
                if len(self._buffer) > 4 * namur.MAX_LINE:  # noise with no line end
                    self._buffer.clear()
                return out
            end = min(ends)
            line = bytes(self._buffer[:end])
            del self._buffer[: end + 1]
            parsed = namur.split_command(line)
            if parsed is None:
                continue
            name, params = parsed
            if arrives is not None and not arrives(name):
                out.append((name, None))
                continue
            out.append((name, self.handle(name, params)))

    # --- the firmware --------------------------------------------------------------------

    def _value(self, value: float, channel: int) -> bytes:
        return namur.value_reply(value, channel, self.space)

    def handle(self, name: str, params: list[str]) -> bytes | None:
        """One command; None where the device stays silent."""
        self.last_command_at = self.clock()
        if self.watchdog_mode == 2 and self.watchdog_tripped:
            self.watchdog_tripped = False  # mode 2 recovers as soon as the PC talks again
        with self.lock:
            try:
                return self._dispatch(name, params)
            except Exception as exc:  # the model failed: a device in trouble says nothing
                self.model_error = exc
                return None

    def _number(self, params: list[str]) -> float | None:
        if len(params) != 1:
            return None
        try:
            return float(params[0])
        except ValueError:
            return None

    def _dispatch(self, name: str, params: list[str]) -> bytes | None:
        d = self.device
        readers = {
            "IN_PV_1": lambda: (d.read_probe_temperature().value, namur.PROBE),
            "IN_PV_2": lambda: (d.read_plate_temperature().value, namur.PLATE),
            "IN_PV_3": lambda: (d.read_plate_temperature().value, namur.SAFETY),
            "IN_PV_4": lambda: (d.read_stir_speed().value, namur.SPEED),
            "IN_PV_5": lambda: (0.0, namur.VISCOSITY),
            "IN_PV_90": lambda: (d.read_weight().value, namur.WEIGHT),
            "IN_SP_1": lambda: (self.setpoints[namur.PROBE], namur.PROBE),
            "IN_SP_2": lambda: (self.setpoints[namur.PLATE], namur.PLATE),
            "IN_SP_3": lambda: (float(getattr(d, "max_temperature_c", 340.0)), namur.SAFETY),
            "IN_SP_4": lambda: (self.setpoints[namur.SPEED], namur.SPEED),
        }
        if name in readers and not params:
            value, channel = readers[name]()
            return self._value(value, channel)
        if name == "IN_NAME":
            return namur.text_reply(self.name, self.space)
        if name == "IN_VERSION":
            return namur.text_reply(self.version, self.space)
        if name == "STATUS_90":
            return namur.status_reply(self._status_word(), self.space)
        value = self._number(params)
        if name in ("OUT_SP_1", "OUT_SP_2") and value is not None:
            if namur.TEMPERATURE_RANGE_C[0] <= value <= min(340.0, getattr(d, "max_temperature_c", 340.0)):
                channel = namur.PROBE if name == "OUT_SP_1" else namur.PLATE
                self.setpoints[channel] = value
                d.set_temperature(value)
            return None
        if name == "OUT_SP_4" and value is not None:
            if namur.SPEED_RANGE_RPM[0] <= value <= namur.SPEED_RANGE_RPM[1]:
                self.setpoints[namur.SPEED] = value
                d.set_stir_speed(value)
            return None
        if name == "OUT_NAME" and len(params) == 1:
            self.name = params[0][:6]
            return None
        if name in ("OUT_SP_12@", "OUT_SP_42@") and value is not None:
            key = "temperature" if name == "OUT_SP_12@" else "speed"
            self.safe_values[key] = value
            return namur.text_reply(f"{value:.1f}", self.space)
        if name in ("OUT_WD1@", "OUT_WD2@", "OUT_SP_WD1@", "OUT_SP_WD2@") and value is not None:
            mode = 1 if "WD1" in name else 2
            if value == 0 and mode == 2:
                self.watchdog_mode, self.watchdog_tripped = 0, False
            elif namur.WATCHDOG_RANGE_S[0] <= value <= namur.WATCHDOG_RANGE_S[1]:
                self.watchdog_mode, self.watchdog_s = mode, value
            return None
        if params:
            return None
        if name in ("START_1", "START_4"):
            if not (self.watchdog_mode == 1 and self.watchdog_tripped):
                (d.start_heater if name == "START_1" else d.start_stirrer)()
            return None
        if name == "STOP_1":
            d.stop_heater()
        elif name == "STOP_4":
            d.stop_stirrer()
        elif name == "START_90":
            self.scale_on = True
            d.tare()
            self.tare_done = True
        elif name == "STOP_90":
            self.scale_on = False
        elif name == "RESET":
            d.stop_heater()
            d.stop_stirrer()
            self.watchdog_mode, self.watchdog_tripped = 0, False
        return None

    def _status_word(self) -> int:
        reading = self.device.read_weight()
        word = 1 << namur.STATUS_POWER_ON
        if self.scale_on:
            word |= 1 << namur.STATUS_SCALE_ON
        if reading.stable:
            word |= 1 << namur.STATUS_STABLE
        if self.tare_done:
            word |= 1 << namur.STATUS_TARE_DONE
        if reading.status == "overload":
            word |= 1 << namur.STATUS_OVERLOAD
        return word

    def poll(self) -> None:
        """Run the watchdog: silence longer than its time sends the plate to its safe state."""
        if not self.watchdog_mode or self.watchdog_tripped:
            return
        if self.clock() - self.last_command_at <= self.watchdog_s:
            return
        self.watchdog_tripped = True
        with self.lock:
            try:
                self._fall_back()
            except Exception as exc:  # keep serving; the test or simulator inspects it
                self.model_error = exc

    def _fall_back(self) -> None:
        if self.watchdog_mode == 1:  # ER 2: heating and stirring off
            self.device.stop_heater()
            self.device.stop_stirrer()
        else:  # PC 2: fall back to the safe values
            self.device.set_temperature(self.safe_values["temperature"])
            self.setpoints[namur.PROBE] = self.setpoints[namur.PLATE] = self.safe_values["temperature"]
            if self.safe_values["speed"] >= namur.SPEED_RANGE_RPM[0]:
                self.device.set_stir_speed(self.safe_values["speed"])
            else:
                self.device.stop_stirrer()
            self.setpoints[namur.SPEED] = self.safe_values["speed"]
