"""Standalone device models for the emulators when no simulator runs them.

They implement the same capabilities as the drivers and the simulator's twins, so an
emulator serves any of them. The physics is deliberately simple (first-order thermal lag
with a bounded ramp, a speed ramp, a scale that answers late and settles) and advances
lazily on the model's clock: each call integrates the time since the previous one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from chembt.capabilities import Device, Reading, Scale, Stirrer, TemperatureController

AMBIENT_C = 22.0


class StandaloneHotplate(Device, TemperatureController, Stirrer, Scale):
    """An IKA RET control-visc on its own: plate, medium probe, stirrer and a late 1 g scale."""

    label = "hotplate"
    resolution_g = 1.0
    profile = "ika"

    def __init__(
        self,
        clock: Callable[[], float] = time.monotonic,
        device_id: str = "hotplate",
        plate_tau_s: float = 40.0,
        probe_tau_s: float = 90.0,
        max_ramp_c_per_s: float = 2.0,
        speed_ramp_rpm_per_s: float = 300.0,
        scale_delay_s: float = 3.0,
        scale_capacity_g: float = 5000.0,
        max_temperature_c: float = 340.0,
    ):
        self.device_id = device_id
        self.max_temperature_c = max_temperature_c
        self._clock = clock
        self.plate_tau_s, self.probe_tau_s, self.max_ramp = plate_tau_s, probe_tau_s, max_ramp_c_per_s
        self.speed_ramp = speed_ramp_rpm_per_s
        self.scale_delay_s, self.scale_capacity_g = scale_delay_s, scale_capacity_g
        self.setpoint_c, self.speed_setpoint_rpm = AMBIENT_C, 0.0
        self.heater_on = self.motor_on = False
        self.plate_c = self.probe_c = AMBIENT_C
        self.speed_rpm = 0.0
        self.load_g = 0.0  # what stands on the plate
        self._tare_g = 0.0
        self._loads: list[tuple[float, float]] = [(clock(), 0.0)]  # (time, load) history for the delay
        self._t = clock()

    def _advance(self) -> float:
        now = self._clock()
        dt, self._t = max(0.0, now - self._t), now
        if dt:
            target = self.setpoint_c if self.heater_on else AMBIENT_C
            step = (target - self.plate_c) * (1.0 - math.exp(-dt / self.plate_tau_s))
            if target > self.plate_c:  # heating is power limited; cooling is not driven
                step = min(step, self.max_ramp * dt)
            self.plate_c += step
            self.probe_c += (self.plate_c - self.probe_c) * (1.0 - math.exp(-dt / self.probe_tau_s))
            wanted = self.speed_setpoint_rpm if self.motor_on else 0.0
            change = max(-self.speed_ramp * dt, min(self.speed_ramp * dt, wanted - self.speed_rpm))
            self.speed_rpm += change
        return now

    def put(self, grams: float) -> None:
        """Change what stands on the plate (the scale sees it ``scale_delay_s`` later)."""
        now = self._advance()
        self.load_g = float(grams)
        self._loads.append((now, self.load_g))

    def identify(self) -> str:
        return "standalone IKA RET control-visc model"

    def set_temperature(self, celsius: float) -> None:
        self._advance()
        self.setpoint_c = float(celsius)

    def start_heater(self) -> None:
        self._advance()
        self.heater_on = True

    def stop_heater(self) -> None:
        self._advance()
        self.heater_on = False

    def set_stir_speed(self, rpm: float) -> None:
        self._advance()
        self.speed_setpoint_rpm = float(rpm)

    def start_stirrer(self) -> None:
        self._advance()
        self.motor_on = True

    def stop_stirrer(self) -> None:
        self._advance()
        self.motor_on = False

    def read_plate_temperature(self) -> Reading:
        return Reading(round(self.plate_c, 1), "°C", True, self._advance())

    def read_probe_temperature(self) -> Reading:
        return Reading(round(self.probe_c, 1), "°C", True, self._advance())

    def read_stir_speed(self) -> Reading:
        return Reading(float(round(self.speed_rpm)), "rpm", True, self._advance())

    def _seen_load(self, now: float) -> tuple[float, bool]:
        """The load as the scale reports it: ``scale_delay_s`` old; stable when it has not changed since."""
        seen = [load for t, load in self._loads if t <= now - self.scale_delay_s]
        value = seen[-1] if seen else self._loads[0][1]
        recent = [load for t, load in self._loads if t > now - 2 * self.scale_delay_s]
        stable = all(abs(load - value) < 1e-9 for load in recent)
        return value, stable

    def read_weight(self) -> Reading:
        now = self._advance()
        value, stable = self._seen_load(now)
        status = "overload" if value > self.scale_capacity_g else "ok"
        return Reading(float(round(value - self._tare_g)), "g", stable, now, status)

    def tare(self) -> None:
        now = self._advance()
        self._tare_g = self._seen_load(now)[0]


class StandaloneBalance(Device, Scale):
    """A Sartorius Entris on its own: 0.01 g, settles in about a second, High above capacity."""

    label = "balance"
    profile = "balance"

    def __init__(
        self,
        clock: Callable[[], float] = time.monotonic,
        device_id: str = "balance",
        capacity_g: float = 220.0,
        settle_s: float = 1.0,
        resolution_g: float = 0.01,
        model: str = "BCE224I-1S",
        serial: str = "0039201234",
        software: str = "00-38-02",
    ):
        self.device_id = device_id
        self._clock = clock
        self.capacity_g, self.settle_s, self.resolution_g = capacity_g, settle_s, resolution_g
        self.ident = {"model": model, "serial": serial, "software": software}
        self.load_g = 0.0
        self.pan_on = True
        self._shown_g = 0.0
        self._offset_g = 0.0
        self._changed_at = clock()
        self._t = clock()

    def _advance(self) -> float:
        now = self._clock()
        dt, self._t = max(0.0, now - self._t), now
        if now - self._changed_at >= self.settle_s:
            self._shown_g = self.load_g  # settled: the cell shows the load
        else:
            self._shown_g += (self.load_g - self._shown_g) * (1.0 - math.exp(-5.0 * dt / self.settle_s))
        return now

    def put(self, grams: float) -> None:
        """Change what stands on the pan."""
        self._advance()
        self.load_g = float(grams)
        self._changed_at = self._clock()

    def identify(self) -> str:
        return f"{self.ident['model']} s/n {self.ident['serial']} sw {self.ident['software']}"

    def read(self) -> Reading:
        now = self._advance()
        if not self.pan_on:
            return Reading(math.nan, "g", False, now, "underload")
        if self._shown_g > self.capacity_g:
            return Reading(math.nan, "g", False, now, "overload")
        quantised = round((self._shown_g - self._offset_g) / self.resolution_g) * self.resolution_g
        stable = now - self._changed_at >= self.settle_s
        return Reading(round(quantised, 6), "g", stable, now)

    def read_weight(self) -> Reading:
        return self.read()

    def tare(self) -> None:
        self._advance()
        self._offset_g = self._shown_g

    def zero(self) -> None:
        self.tare()
