"""The hotplate's plate and the medium on it: a thermal lag and a bounded heating ramp.

The IKA regulates on its external probe in the medium (OUT_SP_1): the plate is driven to
T_set + gain (T_set - T_medium), capped by the plate's safety limit, and moves towards that
at most ``ramp`` degrees a second (the heater's power); switched off or above its target,
it cools towards the room with a long time constant. The medium exchanges heat with the
plate through the vessel's bottom and loses heat to the room:

    C_m dT_m/dt = h_pm (T_plate - T_m) - h_loss (T_m - T_room)

with C_m the contents' heat capacity (J/K). Without a vessel the probe hangs in air at
room temperature.
"""

from __future__ import annotations

from dataclasses import dataclass

PLATE_COOL_TAU_S = 900.0
PROBE_GAIN = 3.0
VESSEL_GLASS_HEAT_CAPACITY_J_PER_K = 30.0  # a dish's glass, heated with its contents


@dataclass
class HotplateThermal:
    ambient_c: float
    ramp_c_per_s: float
    plate_to_medium_w_per_k: float
    medium_loss_w_per_k: float
    plate_max_c: float = 340.0
    plate_c: float = 20.0
    setpoint_c: float = 20.0
    heating: bool = False

    def __post_init__(self) -> None:
        self.plate_c = self.ambient_c

    def plate_target(self, medium_c: float | None) -> float:
        if not self.heating:
            return self.ambient_c
        reference = self.setpoint_c if medium_c is None else medium_c
        target = self.setpoint_c + PROBE_GAIN * (self.setpoint_c - reference)
        return min(max(target, self.ambient_c), self.plate_max_c)

    def step(self, dt: float, medium_c: float | None, medium_heat_capacity: float) -> float | None:
        """Advance the plate and return the medium's new temperature (None without a medium)."""
        target = self.plate_target(medium_c)
        if self.heating and target > self.plate_c:
            self.plate_c = min(target, self.plate_c + self.ramp_c_per_s * dt)
        else:
            # passive cooling towards the room, never below the heater's target when heating
            floor = target if self.heating else self.ambient_c
            self.plate_c = (
                max(floor, self.plate_c - (self.plate_c - self.ambient_c) * dt / PLATE_COOL_TAU_S)
                if self.plate_c > floor
                else self.plate_c
            )
        if medium_c is None:
            return None
        capacity = medium_heat_capacity + VESSEL_GLASS_HEAT_CAPACITY_J_PER_K
        flux = self.plate_to_medium_w_per_k * (self.plate_c - medium_c) - self.medium_loss_w_per_k * (
            medium_c - self.ambient_c
        )
        return medium_c + flux * dt / capacity


def relax_to_room(
    temperature_c: float, ambient_c: float, heat_capacity: float, dt: float, loss_w_per_k: float = 0.3
) -> float:
    """A vessel off the hotplate drifts to room temperature."""
    capacity = heat_capacity + VESSEL_GLASS_HEAT_CAPACITY_J_PER_K
    return temperature_c - loss_w_per_k * (temperature_c - ambient_c) * dt / capacity
