"""The IKA RET control-visc hotplate-stirrer with its built-in scale, over NAMUR and pyserial.

Safety is the driver's job as much as the executive's: a setpoint above the plate's (or
the vessel's) limit is refused before anything is sent, the device watchdog is armed
before the heater starts (a lost link then switches heating and stirring off in the
device itself), and a setpoint is read back after it is written, because the device never
confirms a set command.
"""

from __future__ import annotations

from chembt.capabilities import Clock, Device, Reading, Scale, Stirrer, TemperatureController
from chembt.devices import namur
from chembt.devices.serial_link import SerialDriver
from chembt.devices.settings import SerialSettings
from chembt.errors import DeviceError, InputError

_SETPOINT_TOLERANCE = 0.55  # the device keeps setpoints to 0.1; allow its rounding


class IkaRetControlVisc(SerialDriver, Device, TemperatureController, Stirrer, Scale):
    """Driver for one IKA RET control-visc on ``port`` (a device path or a pyserial URL): a
    temperature controller, a stirrer and a scale (the built-in one, 1 g).

    ``regulate_on`` picks the temperature the heater controls: "probe" (OUT_SP_1, the
    external sensor in the medium; what a heat step wants) or "plate" (OUT_SP_2).
    """

    model = "ika_ret_control_visc"
    label = "hotplate"
    resolution_g = 1.0
    profile = "ika"
    limit_source: str | None = None  # the layout key its max_temperature_c comes from (set by the real backend)

    def __init__(
        self,
        port: str,
        settings: SerialSettings | None = None,
        device_id: str = "hotplate",
        max_temperature_c: float | None = None,
        clock: Clock | None = None,
        on_event=None,
        regulate_on: str = "probe",
        watchdog_s: int = 30,
        safe_temperature_c: float = 25.0,
        serial_factory=None,
    ):
        if regulate_on not in ("probe", "plate"):
            raise InputError(f"{device_id}: regulate_on must be 'probe' or 'plate', not {regulate_on!r}")
        self.device_id = device_id
        limit = namur.TEMPERATURE_RANGE_C[1]
        self.max_temperature_c = min(limit, max_temperature_c) if max_temperature_c is not None else limit
        self._channel = namur.PROBE if regulate_on == "probe" else namur.PLATE
        self.watchdog_s = int(watchdog_s)
        self.safe_temperature_c = float(safe_temperature_c)
        self.watchdog_armed = False
        self._reset_done = False
        self._last_command_at = 0.0
        self._open(port, settings or namur.SETTINGS, f"IKA hotplate '{device_id}'", clock, on_event, serial_factory)
        self._last_command_at = self._now()

    # --- plumbing --------------------------------------------------------------------

    def _emit(self, kind: str, **fields) -> None:
        if kind == "device_command":
            self._last_command_at = self._now()
        super()._emit(kind, **fields)

    def _send(self, name: str, *params) -> None:
        self.link.send(namur.command(name, *params), name)

    def _read_value(self, name: str, channel: int) -> float:
        return self.link.transact(namur.command(name), name, lambda raw: namur.parse_value(raw, channel))

    def _reading(self, quantity: str, value: float, unit: str, stable: bool = True, status: str = "ok") -> Reading:
        reading = Reading(value=value, unit=unit, stable=stable, stamp=self._now(), status=status)
        self._emit("device_reading", quantity=quantity, value=value, unit=unit, stable=stable, status=status)
        return reading

    # --- identity --------------------------------------------------------------------

    def identify(self) -> str:
        """``"IKARET 1102"``: the device's name and firmware version, as it reports them."""

        def text(c: str) -> str:
            return self.link.transact(namur.command(c), c, lambda raw: namur.parse_text(raw, c))

        name, version = text("IN_NAME"), text("IN_VERSION")
        return f"{name} {version}"

    # --- setpoints -------------------------------------------------------------------

    def _check_range(self, what: str, value: float, low: float, high: float, limit_name: str) -> None:
        if not low <= value <= high:
            raise InputError(
                f"{self.device_id} on {self.port}: {what} {value:g} is outside {low:g}..{high:g} ({limit_name})"
            )

    def set_temperature(self, celsius: float) -> None:
        """Write the setpoint and read it back; a mismatch is written once more, then an error."""
        self._check_range(
            "temperature setpoint",
            float(celsius),
            namur.TEMPERATURE_RANGE_C[0],
            self.max_temperature_c,
            "the plate's or vessel's max_temperature_c",
        )
        self._write_verified(f"OUT_SP_{self._channel}", f"IN_SP_{self._channel}", self._channel, float(celsius))

    def set_stir_speed(self, rpm: float) -> None:
        self._check_range("stir speed", float(rpm), *namur.SPEED_RANGE_RPM, "the RET control-visc's range")
        self._write_verified("OUT_SP_4", "IN_SP_4", namur.SPEED, float(round(rpm)))

    def _write_verified(self, out: str, inp: str, channel: int, value: float) -> None:
        for _ in range(2):  # writing a setpoint twice is harmless
            with self.link.lock:
                self._send(out, value)
                echoed = self._read_value(inp, channel)
            if abs(echoed - value) <= _SETPOINT_TOLERANCE:
                return
        raise DeviceError(
            f"{self.device_id} on {self.port}: setpoint {out} {namur.format_number(value)} reads back as {echoed:g}"
        )

    # --- heater, motor, watchdog -------------------------------------------------------

    def arm_watchdog(
        self,
        timeout_s: int | None = None,
        mode: int = 1,
        safe_temperature_c: float | None = None,
        safe_speed_rpm: float = 0.0,
    ) -> None:
        """Arm the device's watchdog: with no command for ``timeout_s`` the device itself
        switches heater and motor off (mode 1) or falls back to the safe values (mode 2).

        The safe values are set first in either mode and their echoes checked. The first
        arming of a session sends RESET (normal operating mode), which clears a watchdog
        error left by an earlier session; nothing of ours is running yet at that point.
        """
        timeout_s = int(self.watchdog_s if timeout_s is None else timeout_s)
        self._check_range("watchdog time", timeout_s, *namur.WATCHDOG_RANGE_S, "NAMUR watchdog range, s")
        if mode not in (1, 2):
            raise InputError(f"{self.device_id}: watchdog mode must be 1 or 2, not {mode!r}")
        safe_t = self.safe_temperature_c if safe_temperature_c is None else float(safe_temperature_c)
        for name, value in (("OUT_SP_12@", safe_t), ("OUT_SP_42@", float(round(safe_speed_rpm)))):
            echo = self.link.transact(namur.command(name, value), name, namur.parse_echo)
            if abs(echo - value) > _SETPOINT_TOLERANCE:
                raise DeviceError(
                    f"{self.device_id} on {self.port}: {name}{namur.format_number(value)} echoed {echo:g}"
                )
        if not self._reset_done:  # a watchdog tripped in an earlier session blocks START until RESET
            self._send("RESET")
            self._reset_done = True
        self._send(f"OUT_WD{mode}@", timeout_s)
        self.watchdog_armed = True
        self._emit(
            "device_watchdog", mode=mode, timeout_s=timeout_s, safe_temperature_c=safe_t, safe_speed_rpm=safe_speed_rpm
        )

    def keepalive(self) -> None:
        """Talk to the device often enough that an armed watchdog does not trip.

        Time is the run's clock, the same one the device's watchdog counts in when the
        simulator runs the emulator; call it every control period (backends do, in step).
        """
        if self.watchdog_armed and self._now() - self._last_command_at > self.watchdog_s / 3.0:
            self.read_plate_temperature()

    def start_heater(self) -> None:
        """Heater on, after the watchdog is armed (never heat without it)."""
        if not self.watchdog_armed:
            self.arm_watchdog()
        self._send("START_1")

    def stop_heater(self) -> None:
        self._send("STOP_1")

    def start_stirrer(self) -> None:
        if not self.watchdog_armed:
            self.arm_watchdog()
        self._send("START_4")

    def stop_stirrer(self) -> None:
        self._send("STOP_4")

    def reset(self) -> None:
        """Back to normal operating mode (clears a tripped watchdog)."""
        self._send("RESET")
        self.watchdog_armed = False

    # --- readings ----------------------------------------------------------------------

    def read_probe_temperature(self) -> Reading:
        return self._reading("probe_temperature", self._read_value("IN_PV_1", namur.PROBE), "°C")

    def read_plate_temperature(self) -> Reading:
        return self._reading("plate_temperature", self._read_value("IN_PV_2", namur.PLATE), "°C")

    def read_safety_temperature(self) -> Reading:
        return self._reading("safety_temperature", self._read_value("IN_PV_3", namur.SAFETY), "°C")

    def read_stir_speed(self) -> Reading:
        return self._reading("stir_speed", self._read_value("IN_PV_4", namur.SPEED), "rpm")

    def read_setpoints(self) -> dict:
        """What the device holds as its targets (IN_SP_1, IN_SP_2, IN_SP_4)."""
        return {
            "probe_c": self._read_value("IN_SP_1", namur.PROBE),
            "plate_c": self._read_value("IN_SP_2", namur.PLATE),
            "speed_rpm": self._read_value("IN_SP_4", namur.SPEED),
        }

    def status_word(self) -> int:
        """The scale's STATUS_90 word (bits in chembt.devices.namur)."""
        return self.link.transact(namur.command("STATUS_90"), "STATUS_90", namur.parse_status)

    def read_weight(self) -> Reading:
        """The built-in scale's weight with its stability and overload bits from STATUS_90."""
        with self.link.lock:
            grams = self._read_value("IN_PV_90", namur.WEIGHT)
            word = self.status_word()
        status = "overload" if word >> namur.STATUS_OVERLOAD & 1 else "ok"
        return self._reading("weight", grams, "g", stable=bool(word >> namur.STATUS_STABLE & 1), status=status)

    def tare(self) -> None:
        """START_90 starts the scale and tares it; STATUS_90's bit 3 says when it is done."""
        self._send("START_90")

    def tare_done(self) -> bool:
        return bool(self.status_word() >> namur.STATUS_TARE_DONE & 1)
