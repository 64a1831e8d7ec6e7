"""heat: bring the medium to a temperature on the hotplate, regulated on the probe, and hold it.

Succeeds once the probe reads within ``tolerance`` of the setpoint and has stayed there
for ``hold``. The setpoint is checked against the device's and the vessel's limits from
the lab layout before the run starts. The heater stays on afterwards (later steps
happen hot) unless ``keep_on`` is false; every abort switches it off (the executive's
safe stop). ``timeout`` bounds the whole heat-up on the run clock. A probe that stays
cold while the plate is at the setpoint is reported (it is not in the medium) instead of
heating on for the whole timeout; ``sensor: plate`` regulates on the plate instead.
"""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt.skill import Param, Skill, SkillManifest
from chembt.errors import Diagnostic, InputError, Location

READ_PERIOD_S = 1.0


class Heat(Skill):
    manifest = SkillManifest(
        name="heat",
        description="heat to a temperature (probe in the medium) and hold it",
        parameters={
            "temperature": Param("temperature", "the setpoint", minimum=-20.0, maximum=340.0),
            "vessel": Param("vessel", "the vessel heated (its limit applies)", default=None),
            "device": Param("device", "the hotplate (default: the lab's)", default=None),
            "tolerance": Param("temperature", "how close counts as reached", default=2.0, minimum=0.1, maximum=20.0),
            "hold": Param("time", "how long to stay within tolerance", default=0.0, minimum=0.0),
            "timeout": Param("time", "longest heat-up allowed", default=3600.0, minimum=1.0),
            "keep_on": Param("bool", "leave the heater on at the end", default=True),
            "sensor": Param("text", "what to regulate on: the probe in the medium, or the plate", default="probe",
                            choices=("probe", "plate")),
            "probe_check": Param("time", "fail when the plate is hot this long and the probe has not warmed", default=300.0,
                                 minimum=10.0),
        },
        requires=("hotplate",),
        writes=("/state/temperature_c",),
        pddl_action="heat",
    )

    def __init__(self, name, args=None, context=None, trajectory=None):
        super().__init__(name, args, context, trajectory)
        self._check_limits()

    def _check_limits(self) -> None:
        lab = self.context.lab
        if lab is None:
            return
        target = self.args["temperature"]
        limits = []
        if self.args["vessel"] in lab.vessels:
            limits.append((lab.vessels[self.args["vessel"]].max_temperature_c, f"vessel {self.args['vessel']}"))
        devices = [lab.devices[self.args["device"]]] if self.args["device"] in lab.devices else lab.devices_with_role("hotplate")
        limits += [(d.max_temperature_c, f"device {d.id}") for d in devices[:1]]
        for limit, what in limits:
            if limit is not None and target > limit:
                raise InputError(Diagnostic(Location(file=f"skill heat ({self.name})"),
                                            f"parameter 'temperature': {target:g} °C is above the {what} limit of {limit:g} °C"))

    def time_limit(self) -> float:
        return self.args["timeout"]

    def initialise(self) -> None:
        self.device = self.context.device(self.args["device"], "hotplate")
        self.device.set_temperature(self.args["temperature"])
        self.device.start_heater()
        self.event("heat_start", device=self.device.device_id, setpoint_c=self.args["temperature"])
        self._read_at = self.now()
        self._within_since: float | None = None
        self._start_c: float | None = None
        self._plate_hot_since: float | None = None

    def update(self) -> Status:
        now = self.now()
        if now < self._read_at:
            return Status.RUNNING
        self._read_at = now + READ_PERIOD_S
        probe = self.args["sensor"] == "probe"
        reading = self.device.read_probe_temperature() if probe else self.device.read_plate_temperature()
        current = reading.value
        if self._start_c is None:
            self._start_c = current
        if probe and self._probe_left_out(now, current):
            self.device.stop_heater()
            return Status.FAILURE
        self.write("/state/temperature_c", current)
        target, tolerance = self.args["temperature"], self.args["tolerance"]
        self.progress = (current, target, "°C")
        self.feedback_message = f"{current:.1f} °C of {target:g} °C"
        if abs(current - target) > tolerance:
            self._within_since = None
            return Status.RUNNING
        if self._within_since is None:
            self._within_since = reading.stamp or now
        if now - self._within_since + 1e-9 >= self.args["hold"]:
            if not self.args["keep_on"]:
                self.device.stop_heater()
            self.feedback_message = f"at {current:.1f} °C (setpoint {target:g} °C)"
            return Status.SUCCESS
        return Status.RUNNING

    def _probe_left_out(self, now: float, probe_c: float) -> bool:
        """The plate is at the setpoint but the probe has not warmed: it is not in the medium."""
        target, tolerance = self.args["temperature"], self.args["tolerance"]
        if target <= self._start_c + tolerance or int(now) % 5:  # nothing to see when cooling; read the plate every 5 s
            return False
        plate_c = self.device.read_plate_temperature().value
        if plate_c < target - tolerance:
            self._plate_hot_since = None
            return False
        if self._plate_hot_since is None:
            self._plate_hot_since = now
        if now - self._plate_hot_since >= self.args["probe_check"] and probe_c - self._start_c < 1.0:
            self.feedback_message = (f"the plate is at {plate_c:.0f} °C but the probe still reads {probe_c:.1f} °C "
                                     f"after {self.args['probe_check']:g} s: is the probe in the medium?")
            return True
        return False

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and hasattr(self, "device"):
            self.device.stop_heater()  # interrupted (timeout, halt): no heater left on unattended
