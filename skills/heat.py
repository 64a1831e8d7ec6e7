"""heat: bring the medium to a temperature on the hotplate, regulated on the probe, and hold it.

XDL's heating steps map onto the arguments the planner passes: HeatChillToTemp waits
until the probe reads within ``tolerance`` of ``temperature_c`` (``active``), then the
heater stays on for the steps that follow; StartHeatChill (``active`` false) switches it
on and goes on at once; HeatChill holds the temperature for ``duration_s`` and then
switches off; StopHeatChill (``off``) switches it off. ``stir_speed_rpm`` stirs while
heating. The setpoint is checked against the device's and the vessel's limits from the
lab layout before the run starts; every abort switches the heater off (the executive's
safe stop, and this skill's own terminate). ``timeout`` bounds the heat-up on the run
clock. ``sensor: plate`` regulates on the plate instead.

What is in the dish is the medium, and a dry powder heats far more slowly than a liquid
(the probe in it reads the powder). So the heat-up is judged by what the probe does, not
by a fixed time: while the plate is hot the probe must keep approaching the setpoint, by
at least ``min_rise`` every ``probe_check`` (else: a clear error, the probe is not in the
medium or the medium does not take heat), and the time it still needs at the rate it has
warmed over that window must fit in what is left of ``timeout`` (else: a clear error that
says how long it would take). A slow powder that keeps warming is waited for; one that
settles most of the way there (the plate at its regulation's limit, the powder short of the
setpoint by a few °C) ends the heat-up with the heater on and says so (``heat_settled``): the
water that follows conducts far better, and a look waits for the probe again.

The setpoint goes on the blackboard (``/state/heat_setpoint``) while the heater is on, so
that a look (observe_turbidity) is judged only once the probe is back near it.
"""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt.skill import Param, PddlBinding, Port, Skill, SkillManifest
from chembt.errors import Diagnostic, InputError, Location

READ_PERIOD_S = 1.0
PLATE_CHECK_PERIOD_S = 5.0
SETTLED_SHARE = 0.75  # a probe that stopped this far of the way to the setpoint is in a medium at its steady state
# (a probe left in the air near a hot plate stays within a few °C of the room)
HEAT_SETPOINT_PORT = Port(
    "/state/heat_setpoint", dict, "the heater's setpoint while it is on: device, setpoint_c (None once off)"
)


class Heat(Skill):
    manifest = SkillManifest(
        name="heat",
        description="heat to a temperature (probe in the medium) and hold it",
        parameters={
            "temperature_c": Param("temperature", "the setpoint", default=None, minimum=-20.0, maximum=340.0),
            "vessel": Param("vessel", "the vessel heated (its limit applies)", default=None),
            "device": Param("device", "the hotplate (default: the lab's)", default=None),
            "active": Param("bool", "wait until the setpoint is reached", default=True),
            "duration_s": Param("time", "hold this long, then switch off (XDL HeatChill)", default=None, minimum=0.0),
            "off": Param("bool", "switch the heater off (XDL StopHeatChill)", default=False),
            "stir_speed_rpm": Param("speed", "stir while heating", default=None, minimum=50.0, maximum=1700.0),
            "tolerance": Param("temperature", "how close counts as reached", default=2.0, minimum=0.1, maximum=20.0),
            "timeout": Param(
                "time",
                "longest heat-up allowed (a slow powder that keeps warming may take hours)",
                default=14400.0,
                minimum=1.0,
            ),
            "sensor": Param(
                "text",
                "what to regulate on: the probe in the medium, or the plate",
                default="probe",
                choices=("probe", "plate"),
            ),
            "probe_check": Param(
                "time",
                "while the plate is hot, the probe must approach the setpoint by min_rise in each window this long",
                default=300.0,
                minimum=10.0,
            ),
            "min_rise": Param(
                "temperature",
                "the least approach per probe_check window (the probe's noise is 0.1 °C)",
                default=0.3,
                minimum=0.05,
            ),
        },
        requires=("hotplate",),
        outputs={
            "last_temperature_c": Port("/state/temperature_c", float, "the last temperature read (°C)"),
            "setpoint": HEAT_SETPOINT_PORT,
        },
        pddl_action="heat",
        pddl=PddlBinding(args={"vessel": "?v", "device": "?s"}),
    )

    def __init__(self, name, args=None, context=None, trajectory=None, remap=None):
        super().__init__(name, args, context, trajectory, remap=remap)
        if self.args["temperature_c"] is None and not self.args["off"]:
            raise InputError(
                Diagnostic(
                    Location(file=f"skill heat ({name})"),
                    "parameter 'temperature_c' is required unless the heater is switched off",
                )
            )
        self._check_limits()

    def _check_limits(self) -> None:
        lab = self.context.lab
        target = self.args["temperature_c"]
        if lab is None or target is None:
            return
        limits = []
        if self.args["vessel"] in lab.vessels:
            limits.append((lab.vessels[self.args["vessel"]].max_temperature_c, f"vessel {self.args['vessel']}"))
        devices = (
            [lab.devices[self.args["device"]]]
            if self.args["device"] in lab.devices
            else lab.devices_with_role("hotplate")
        )
        limits += [(d.max_temperature_c, f"device {d.id}") for d in devices[:1]]
        for limit, what in limits:
            if limit is not None and target > limit:
                raise InputError(
                    Diagnostic(
                        Location(file=f"skill heat ({self.name})"),
                        f"parameter 'temperature_c': {target:g} °C is above the {what} limit of {limit:g} °C",
                    )
                )

    def time_limit(self) -> float:
        hold = self.args["duration_s"] or 0.0
        return self.args["timeout"] + hold

    def initialise(self) -> None:
        self.device = self.context.temperature_controller_for(self.args["vessel"], self.args["device"])
        self._read_at = self.now()
        self._within_since: float | None = None
        self._start_c: float | None = None
        self._plate_hot_since: float | None = None
        self._plate_checked_at = -1e9
        self._started = self.now()
        self._probe_history: list[tuple[float, float]] = []  # (time, probe °C) while the plate is hot
        if self.args["off"]:
            self.device.stop_heater()
            self.set("setpoint", None)
            self.event("heat_stop", device=self.device.device_id)
            return
        self.device.set_temperature(self.args["temperature_c"])
        self.device.start_heater()
        self.set("setpoint", {"device": self.device.device_id, "setpoint_c": float(self.args["temperature_c"])})
        if self.args["stir_speed_rpm"]:
            stirrer = self.context.stirrer_for(self.args["vessel"], self.args["device"])
            stirrer.set_stir_speed(self.args["stir_speed_rpm"])
            stirrer.start_stirrer()
        self.event("heat_start", device=self.device.device_id, setpoint_c=self.args["temperature_c"])

    def update(self) -> Status:
        if self.args["off"]:
            self.feedback_message = "heater off"
            return Status.SUCCESS
        if not self.args["active"]:
            self.feedback_message = f"heating to {self.args['temperature_c']:g} °C in the background"
            return Status.SUCCESS
        now = self.now()
        if now < self._read_at:
            return Status.RUNNING
        self._read_at = now + READ_PERIOD_S
        probe = self.args["sensor"] == "probe"
        reading = self.device.read_probe_temperature() if probe else self.device.read_plate_temperature()
        current = reading.value
        if self._start_c is None:
            self._start_c = current
        self.set("last_temperature_c", float(current))
        verdict = self._probe_check(now, current) if probe else None
        if verdict == "left out":
            self.device.stop_heater()
            self.set("setpoint", None)
            return Status.FAILURE
        if verdict == "settled":  # the heater stays on at the setpoint; what follows reads the probe as it is
            self.event(
                "heat_settled", device=self.device.device_id, setpoint_c=self.args["temperature_c"], probe_c=current
            )
            return Status.SUCCESS
        target, tolerance = self.args["temperature_c"], self.args["tolerance"]
        self.progress = (current, target, "°C")
        if self._plate_hot_since is None:
            self.feedback_message = f"{current:.1f} °C of {target:g} °C"
        if abs(current - target) > tolerance:
            self._within_since = None
            return Status.RUNNING
        if self._within_since is None:
            self._within_since = now
        hold = self.args["duration_s"] or 0.0
        if now - self._within_since + 1e-9 >= hold:
            if self.args["duration_s"] is not None:
                self.device.stop_heater()
                self.set("setpoint", None)
            self.feedback_message = f"at {current:.1f} °C (setpoint {target:g} °C)" + (
                f", held {hold:g} s" if hold else ""
            )
            return Status.SUCCESS
        return Status.RUNNING

    def _probe_check(self, now: float, probe_c: float) -> str | None:
        """While the plate is hot: "left out" where the probe does not approach the setpoint fast enough to get
        there in time; "settled" where it stopped most of the way there (``SETTLED_SHARE``: a dry powder on a plate
        at its regulation's limit has a steady state a few °C short); None while it approaches."""
        target, tolerance = self.args["temperature_c"], self.args["tolerance"]
        if target <= self._start_c + tolerance or now - self._plate_checked_at < PLATE_CHECK_PERIOD_S:
            return None  # nothing to see when cooling; the plate is read every few seconds
        self._plate_checked_at = now
        plate_c = self.device.read_plate_temperature().value
        if plate_c < target - tolerance:
            self._plate_hot_since = None
            self._probe_history.clear()
            return None
        if self._plate_hot_since is None:
            self._plate_hot_since = now
        self._probe_history.append((now, probe_c))
        window = self.args["probe_check"]
        if now - self._plate_hot_since < window:
            return None
        past = [(t, c) for t, c in self._probe_history if t <= now - window]
        t0, c0 = past[-1]
        del self._probe_history[: len(past) - 1]
        rise = probe_c - c0
        if rise < self.args["min_rise"]:
            if probe_c - self._start_c >= SETTLED_SHARE * (target - self._start_c):
                self.feedback_message = (
                    f"the medium settled at {probe_c:.1f} °C, {target - probe_c:.1f} °C below the setpoint "
                    f"{target:g} °C, with the plate at {plate_c:.0f} °C (it rose {rise:.1f} °C in the last "
                    f"{now - t0:.0f} s): going on with the heater on; a look reports the temperature the probe reads"
                )
                return "settled"
            self.feedback_message = (
                f"the plate is at {plate_c:.0f} °C but the probe went from {c0:.1f} to {probe_c:.1f} °C "
                f"in {now - t0:.0f} s (less than {self.args['min_rise']:g} °C): is the probe in the medium?"
            )
            return "left out"
        rate = rise / (now - t0)
        needed = (target - tolerance - probe_c) / rate
        left = self.args["timeout"] - (now - self._started)
        if needed > left:
            self.feedback_message = (
                f"the probe reads {probe_c:.1f} °C and warms {60 * rate:.2f} °C/min: it would reach "
                f"{target - tolerance:g} °C in about {needed / 60:.0f} min, beyond the heat-up's timeout "
                f"({self.args['timeout'] / 60:g} min; {max(left, 0) / 60:.0f} min left)"
            )
            return "left out"
        self.feedback_message = f"{probe_c:.1f} °C of {target:g} °C, warming {60 * rate:.2f} °C/min"
        return None

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and hasattr(self, "device"):
            self.device.stop_heater()  # interrupted (timeout, halt): no heater left on unattended
            self.set("setpoint", None)
