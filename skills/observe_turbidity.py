"""observe_turbidity: look at the dish, measure its turbidity, and say whether the solute dissolved.

The camera is above the dish (the planner's view configuration). After the stirring
bubbles have gone (``settle_s``) the skill takes ``frames`` images, measures each
(:mod:`chembt.perception.turbidity`: Hough dish, square region, mean HSV V) and averages
them (the first image is a whole frame, the others only the region around the dish it
found there, as a camera's ROI readout gives it), then:

* ``procedure="solubility"`` (the loop's condition): weighs the water added so far by
  difference on the balance under the water beaker (cross-checked against the pours' own
  readings: when the two disagree, the beaker is not on the balance any more and the
  pours' readings carry the count on from the last look they agreed at, as the result's ``water_source`` says), feeds the observation to the
  :class:`~chembt.procedures.SolubilityProcedure` on the blackboard, sets the next water
  increment for the pour skill (``/procedure/next_increment``) and succeeds once the
  solute has dissolved, writing the solubility to the results; otherwise it fails (one
  more round of the loop). The solute's mass is what its stock lost on the balance
  (weighed before and after its pour, 0.01 g) where the plan weighed it, else the pour's
  own reading (the IKA's 1 g); the result says which (``solute_source``). While the
  turbidity at the same water still falls it first stirs on (``restir_s`` at a time, at
  ``restir_rpm``, waiting for the bar to stop before looking again;
  :class:`~chembt.procedures.solubility.StirOn` decides), so that a solution still
  clearing near saturation is not counted as needing more water;
* ``procedure="recrystallisation"``: feeds the observation to the recrystallisation
  monitor (``phase`` says heating, hot or cooling) and succeeds (with ``until`` set, only
  once dissolved hot or crystals were seen while cooling);
* ``procedure="none"``: the paper's rule alone, succeeding when the relative change from
  the previous observation is below ``threshold``.

The skill is a subtree of phases (:class:`chembt.bt.phases.PhasedSkill`), each a status
change of its own in the live view, the record and the BT.CPP export: ``settle`` (the
bubbles go), ``capture`` (the frames), ``stir on`` (solubility: re-stir while the
turbidity at the same water still falls), ``weigh water`` (solubility: the water added so
far, by difference) and ``judge`` (the procedure's decision). The phases pass the
observation on through the skill's ports (``turbidity``, ``spread``, ``cut_short``,
``water_g``, ``restirs``); the chemistry (what the readings mean) is
:mod:`chembt.procedures`.

Every value goes to the run record, and each image too when the record has a folder.
"""

from __future__ import annotations

from dataclasses import astuple
from pathlib import Path
from typing import ClassVar

import cv2
import numpy as np
from py_trees.common import Status

from chembt.bt.belief import SCENE_PORT
from chembt.bt.phases import Phase, PhasedSkill
from chembt.bt.skill import Param, PddlBinding, Port, SkillManifest, result_port
from chembt.chemistry import substance
from chembt.errors import DeviceError, InputError
from chembt.perception.turbidity import measure_turbidity
from chembt.procedures import (
    BeakerLedger,
    BeakerReading,
    DishLoss,
    RecrystallisationMonitor,
    SolubilityProcedure,
    StirOn,
    poured_into,
    relative_change,
    solute_mass,
    start_solubility,
    water_by_difference,
)
from skills.heat import HEAT_SETPOINT_PORT
from skills.tare import ZEROED_PORT
from skills.weigh import read_stable

__all__ = ["ObserveTurbidity", "start_solubility", "dish_region"]

FRAME_PERIOD_S = 0.2
DISH_REGION_MARGIN = 0.25  # of the dish's radius, around its square, in the frames after a look's first
SPIN_DOWN_RPM = 50.0  # the stirrer's reading below which the bar has stopped
SPIN_DOWN_MAX_S = 15.0
PROCEDURES = ("solubility", "recrystallisation", "none")


class ObserveTurbidity(PhasedSkill):
    manifest = SkillManifest(
        name="observe_turbidity",
        description="measure the dish's turbidity from the camera; succeed once dissolved",
        parameters={
            "vessel": Param("vessel", "the dish looked at"),
            "q": Param("json", "the view configuration (planner data)", default=None),
            "threshold": Param(
                "fraction",
                "relative change between observations that means dissolved",
                default=0.02,
                minimum=1e-4,
                maximum=0.5,
            ),
            "frames": Param("integer", "images averaged per observation", default=5, minimum=1, maximum=50),
            "settle_s": Param("time", "wait for the stirring bubbles to go", default=3.0, minimum=0.0),
            "procedure": Param("text", "what the observation is for", default="solubility", choices=PROCEDURES),
            "phase": Param("text", "recrystallisation: heating, hot or cooling", default="hot"),
            "until": Param("text", "recrystallisation: succeed only once 'dissolved' or 'crystals'", default=None),
            "solute": Param("text", "the solute (default: the solid in the dish per the layout)", default=None),
            "solute_g": Param(
                "mass", "the solute's mass (default: what was poured, else the layout's)", default=None, minimum=0.0
            ),
            "water_source": Param("vessel", "the water beaker weighed by difference", default=None),
            "balance": Param("device", "the balance under the water beaker (default: the lab's)", default=None),
            "settle_weight_s": Param("time", "longest wait for a stable balance reading", default=10.0, minimum=0.2),
            "restir_s": Param(
                "time", "solubility: stir this much more while the turbidity still falls", default=60.0, minimum=0.0
            ),
            "restir_rpm": Param(
                "speed",
                "solubility: speed of that stirring (fast: the last solid dissolves slowly)",
                default=1200.0,
                minimum=50.0,
                maximum=1700.0,
            ),
            "max_restirs": Param(
                "integer",
                "solubility: at most this many extra stirs per observation",
                default=12,
                minimum=0,
                maximum=100,
            ),
            "estimate": Param(
                "number",
                "solubility: the chemist's estimate, g per 100 g water (the experiment's Monitor solubility_estimate); "
                "only skips the coarse search, never read from a handbook",
                default=None,
                minimum=1e-3,
            ),
            "temperature_tolerance": Param(
                "temperature",
                "solubility: judge a look only once the probe is this close to the heating's setpoint",
                default=1.0,
                minimum=0.1,
                maximum=10.0,
            ),
            "dish_weigh_s": Param(
                "time",
                "solubility: read the dish's own scale this long, stirring, for the water it lost (0: not at all; "
                "the simulator's IKA wanders by ~0.5 g over a 12 s mean, ~0.25 g over 30 s)",
                default=30.0,
                minimum=0.0,
            ),
            "temperature_wait_s": Param(
                "time",
                "solubility: longest wait for the probe to come back to the setpoint while it still moves",
                default=900.0,
                minimum=0.0,
            ),
        },
        requires=("camera",),
        inputs={
            "solubility": Port("/procedure/solubility", SolubilityProcedure, "the solubility search so far"),
            "recrystallisation": Port("/procedure/recrystallisation", RecrystallisationMonitor),
            "weights": Port(
                "/procedure/weights", dict, "the balance's readings by name (weigh); start, water_agreed: the water's"
            ),
            "pours_total": Port("/pours/total", dict, "what the pours read, by (target, reagent)"),
            "history": Port("/turbidity/history", list),
            "solute_source": Port("/procedure/solute_source", dict),
            "water_weighing": Port(
                "/procedure/water_source",
                dict,
                "how the water was weighed (water_source, water_source_why, from_water_g / from_poured_g)",
            ),
            "scene": SCENE_PORT,
            "heat_setpoint": HEAT_SETPOINT_PORT,
            "dish_loss": Port("/procedure/dish_loss", DishLoss, "the water the dish lost (its own scale)"),
            "zeroed": ZEROED_PORT,
            "pours_last": Port("/pours/last", dict, "the last pour: target, reagent, done_s"),
        },
        outputs={
            "solubility": Port("/procedure/solubility", SolubilityProcedure),
            "recrystallisation": Port("/procedure/recrystallisation", RecrystallisationMonitor),
            "next_increment": Port("/procedure/next_increment", dict, "the water the next pour adds"),
            "solute_source": Port("/procedure/solute_source", dict),
            "water_weighing": Port(
                "/procedure/water_source",
                dict,
                "how the water was weighed (water_source, water_source_why, from_water_g / from_poured_g)",
            ),
            "weights": Port("/procedure/weights", dict),
            "dish_loss": Port("/procedure/dish_loss", DishLoss),
            "history": Port("/turbidity/history", list),
            **{
                f"results_{name}": result_port(name, kind)
                for name, kind in (
                    ("turbidity", float),
                    ("solubility_g_per_100g", float),
                    ("temperature_c", (float, int)),
                    ("solubility", dict),
                    ("recrystallisation", dict),
                    ("dissolved", bool),
                )
            },
        },
        pddl_action="observe_turbidity",
        pddl=PddlBinding(args={"vessel": "?v", "q": "?q"}),  # (:action observe_turbidity :parameters (?v ?p ?q))
    )

    def phases(self) -> list[Phase]:
        procedure = self.args["procedure"]
        phases: list[Phase] = (
            [WeighBeaker("weigh the water beaker", self), AtTemperature("at temperature", self)]
            if procedure == "solubility"
            else []
        )
        phases += [
            Settle(f"settle {self.args['settle_s']:g} s", self),
            Capture(f"capture {self.args['frames']} frames", self),
        ]
        if procedure == "solubility":
            if self.args["max_restirs"] > 0:
                phases.append(StirOnWhileClearing("stir on while clearing", self))
            if self.args["dish_weigh_s"] > 0:
                phases.append(WeighDish("weigh the dish", self))
            phases.append(WeighWater("weigh water", self))
            phases.append(JudgeSolubility("judge dissolved", self))
        elif procedure == "recrystallisation":
            phases.append(JudgeRecrystallisation(f"judge ({self.args['phase']})", self))
        else:
            phases.append(JudgeChange("judge change", self))
        return phases

    def check(self) -> list[str]:
        """Compile time: a solubility observation must know its solute, from the arguments, the pours of a
        solid into the vessel earlier in the plan, or the layout (else JudgeSolubility would fail mid-run)."""
        lab, vessel = self.context.lab, self.args["vessel"]
        if self.args["procedure"] != "solubility" or lab is None:
            return []
        planned: dict[str, float] = {}
        for action in self.plan_before:
            args = action.args
            if action.name != "pour" or args.get("target") != vessel or args.get("vessel") not in lab.vessels:
                continue
            solids = lab.vessels[args["vessel"]].contents.solids
            reagent = args.get("reagent") or (max(solids, key=solids.get) if solids else None)
            if reagent is not None and reagent != "water":
                planned[reagent] = planned.get(reagent, 0.0) + float(args.get("target_g") or 0.0)
        try:
            solute_mass(
                vessel, self.args["solute"], self.args["solute_g"], {}, planned, lab.vessels[vessel].contents.solids
            )
        except InputError as exc:
            return [d.message for d in exc.diagnostics]
        return []

    def variant(self) -> str:
        return self.args["procedure"]

    def initialise(self) -> None:
        super().initialise()
        self.feedback_message = f"waiting {self.args['settle_s']:g} s for the bubbles to go"

    @property
    def restirs(self) -> int:
        """How many extra stirs the last run of this node made (its ``restirs`` port)."""
        return int(self.port("restirs") or 0)

    def temperature(self) -> float | None:
        """The probe's temperature, or None in a lab without a hotplate (a failing probe raises)."""
        controller = self.context.temperature_controller_for(self.args["vessel"], required=False)
        if controller is None:
            return None
        return float(controller.read_probe_temperature().value)

    def history(self, turbidity: float) -> list[float]:
        """Every observation of this run so far, this one appended (``/turbidity/history``)."""
        history = list(self.read("/turbidity/history") or [])
        history.append(turbidity)
        self.write("/turbidity/history", history)
        return history


# -- the phases -----------------------------------------------------------------------------
class TurbidityPhase(Phase):
    """A phase of observe_turbidity (its skill is one)."""

    skill: ObserveTurbidity


class AtTemperature(TurbidityPhase):
    """Solubility: while a heat step's setpoint holds, look only once the probe is back within
    ``temperature_tolerance`` of it (cold water poured into a hot dish cooled it), stirring meanwhile so that
    the solute dissolves at that temperature. While the probe still moves towards the setpoint it is waited
    for (at most ``temperature_wait_s``); a probe that has settled outside the band (a plate regulating a little
    below its setpoint) is taken as it is, and the result reports the temperature the probe measured."""

    SETTLED_C_PER_MIN = 0.1
    HOLD_S = 30.0

    def initialise(self) -> None:
        setpoint = self.skill.read(HEAT_SETPOINT_PORT.key)
        self.controller = self.context.temperature_controller_for(self.args["vessel"], required=False)
        self.setpoint = None if (setpoint is None or self.controller is None) else float(setpoint["setpoint_c"])
        self.stirrer = self.context.stirrer_for(self.args["vessel"], required=False)
        self.started = self.next_read = self.now()
        self.readings: list[tuple[float, float]] = []
        self.stirring = False
        self.stopping_at: float | None = None
        self.within_since: float | None = None

    def update(self) -> Status:
        if self.setpoint is None:
            return Status.SUCCESS  # no heating going on: the room's temperature is measured as it is
        now = self.now()
        if self.stopping_at is not None:  # the bar spins down before the look (bubbles, a swirling surface)
            if now - self.stopping_at < SPIN_DOWN_MAX_S and self.stirrer.read_stir_speed().value > SPIN_DOWN_RPM:
                return Status.RUNNING
            return Status.SUCCESS
        if now < self.next_read:
            return Status.RUNNING
        self.next_read = now + 1.0
        probe = float(self.controller.read_probe_temperature().value)
        self.readings.append((now, probe))
        off = probe - self.setpoint
        self.feedback_message = f"probe {probe:.1f} °C, setpoint {self.setpoint:g} °C"
        if abs(off) > self.args["temperature_tolerance"]:
            self.within_since = None
        elif self.within_since is None:
            self.within_since = now
        # back within the band and staying there (a dish the cold water cooled overshoots, then settles)
        done = self.within_since is not None and now - self.within_since >= self.HOLD_S
        if not done and self.within_since is None:
            past = [c for t, c in self.readings if t <= now - 60.0]
            settled = bool(past) and abs(probe - past[-1]) < self.SETTLED_C_PER_MIN
            timed_out = now - self.started >= self.args["temperature_wait_s"]
            if settled or timed_out:
                self.event(
                    "temperature_off_setpoint",
                    probe_c=probe,
                    setpoint_c=self.setpoint,
                    waited_s=round(now - self.started, 1),
                    why="settled" if settled else "waited the limit",
                )
                done = True
        if not done and self.stirrer is not None and not self.stirring:
            self.stirrer.set_stir_speed(self.args["restir_rpm"])
            self.stirrer.start_stirrer()
            self.stirring = True
        if not done:
            return Status.RUNNING
        if not self.stirring:
            return Status.SUCCESS
        self.stirrer.stop_stirrer()
        self.stopping_at = now
        return Status.RUNNING


class Settle(TurbidityPhase):
    """Wait ``settle_s`` on the run clock: the stirring bubbles go before a look."""

    def initialise(self) -> None:
        self.until = self.now() + self.args["settle_s"]
        self.feedback_message = f"waiting {self.args['settle_s']:g} s for the bubbles to go"

    def update(self) -> Status:
        return Status.RUNNING if self.now() < self.until else Status.SUCCESS


class Frames:
    """Takes ``frames`` images one period apart and averages their turbidity (the first a whole frame,
    the others the dish's region only, as a camera's ROI readout gives it)."""

    def __init__(self, phase: TurbidityPhase):
        self.phase = phase
        self.values: list[float] = []
        self.next_at = -1.0
        self.region: tuple[int, int, int, int] | None = None

    def poll(self) -> tuple[float, float] | None:
        """(mean turbidity, its standard error) once every frame is in, None meanwhile."""
        phase = self.phase
        now = phase.now()
        if now < self.next_at:
            return None
        self.next_at = now + FRAME_PERIOD_S
        camera = phase.backend.camera
        image = camera.capture() if self.region is None else camera.capture_region(*self.region)
        lo, hi = radius_bounds(phase.skill)
        m = measure_turbidity(image.rgb, stamp=image.stamp, min_radius_px=lo, max_radius_px=hi)
        self.values.append(m.value)
        save_image(phase.skill, image, len(self.values))
        if self.region is None:
            self.region = dish_region(m.circle, image.origin)
        if len(self.values) < phase.args["frames"]:
            return None
        value = float(np.mean(self.values))
        # the frames' scatter (a flickering light, sensor noise): how far apart two looks may be and still agree
        spread = float(np.std(self.values, ddof=1) / np.sqrt(len(self.values))) if len(self.values) > 1 else 0.0
        return value, spread


class Capture(TurbidityPhase):
    """The look: the frames' mean turbidity and its standard error onto the ``turbidity`` and ``spread`` ports,
    and the probe's temperature then (``look_c``: what the result reports)."""

    writes = ("turbidity", "spread", "look_c", "look_t")

    def initialise(self) -> None:
        self.frames = Frames(self)
        self.feedback_message = f"capturing {self.args['frames']} frames"

    def update(self) -> Status:
        done = self.frames.poll()
        if done is None:
            return Status.RUNNING
        self.set("turbidity", done[0])
        self.set("spread", done[1])
        self.set("look_c", self.skill.temperature())
        self.set("look_t", self.now())  # when the dish looked like this (its water then is what the look counts)
        self.feedback_message = f"turbidity {done[0]:.1f} (+-{done[1]:.1f})"
        return Status.SUCCESS


class StirOnWhileClearing(TurbidityPhase):
    """Solubility: while the turbidity at the same water still falls, stir ``restir_s`` more, wait for the
    bar to stop and the bubbles to go, and look again (:class:`~chembt.procedures.StirOn` decides), so that a
    solution still clearing near saturation is not counted as needing more water."""

    reads = ("turbidity", "spread")
    writes = ("turbidity", "spread", "restirs", "cut_short", "look_c", "look_t")

    def initialise(self) -> None:
        self.stirrer = self.context.stirrer_for(self.args["vessel"], required=False)
        proc = self.skill.read("/procedure/solubility")
        self.rule = None
        if proc is not None and self.stirrer is not None:
            self.rule = StirOn(
                proc, step_s=self.args["restir_s"], max_total_s=self.args["restir_s"] * self.args["max_restirs"]
            )
        self.stage = "decide"
        self.stage_at = self.now()
        self.frames: Frames | None = None
        self.set("restirs", 0)
        self.set("cut_short", False)

    def update(self) -> Status:
        now = self.now()
        if self.stage == "decide":
            if self.rule is None:
                return Status.SUCCESS  # the first look of a run, or no stirrer: the look counts as it is
            value = self.get("turbidity")
            if self.rule.more_stirring(value, now, self.get("spread")) <= 0:
                self.set("cut_short", self.rule.cut_short)
                return Status.SUCCESS
            restirs = self.get("restirs") + 1
            self.set("restirs", restirs)
            self.stirrer.set_stir_speed(self.args["restir_rpm"])
            self.stirrer.start_stirrer()
            self.event("restir", value=value, restirs=restirs, seconds=self.args["restir_s"])
            self.feedback_message = f"turbidity {value:.1f} still falling: stirring {self.args['restir_s']:g} s more"
            self.stage, self.stage_at = "stir", now
        if self.stage == "stir":
            if now - self.stage_at < self.args["restir_s"]:
                self.progress = (now - self.stage_at, self.args["restir_s"], "s")
                return Status.RUNNING
            self.progress = None
            self.stirrer.stop_stirrer()
            self.stage, self.stage_at = "spin down", now
        if self.stage == "spin down":
            # the bubbles go once the bar has stopped: wait for the stirrer's own reading (a fast stir takes seconds)
            if now - self.stage_at < SPIN_DOWN_MAX_S and self.stirrer.read_stir_speed().value > SPIN_DOWN_RPM:
                return Status.RUNNING
            self.stage, self.stage_at = "settle", now
            self.feedback_message = f"waiting {self.args['settle_s']:g} s for the bubbles to go"
            return Status.RUNNING
        if self.stage == "settle":
            if now - self.stage_at < self.args["settle_s"]:
                return Status.RUNNING
            self.stage, self.frames = "look", Frames(self)
        done = self.frames.poll()
        if done is None:
            return Status.RUNNING
        self.set("turbidity", done[0])
        self.set("spread", done[1])
        self.set("look_c", self.skill.temperature())
        self.set("look_t", self.now())  # when the dish looked like this (its water then is what the look counts)
        self.stage = "decide"
        return Status.RUNNING


class WeighDish(TurbidityPhase):
    """Solubility: the dish's own scale (the hotplate's, 1 g), read every 0.1 s for ``dish_weigh_s`` while the bar
    stirs fast (its vibration dithers the last digit), onto ``dish_g``. The scale keeps one zero for the whole
    search, so each look's mean is an independent measurement of what the dish holds (the simulated IKA's readings
    wander: ~0.5 g over a 12 s mean, ~0.25 g over 30 s); with the water the balance says was added, a fit over all
    looks gives what the dish lost (:class:`DishLoss`)."""

    writes = ("dish_g", "dish_t")
    START_S = 4.0  # the stirring's noise reaches the display (its delay and filter) before the readings count

    def initialise(self) -> None:
        self.set("dish_g", None)
        self.set("dish_t", None)
        self.scale = self.context.scale_under(self.args["vessel"], required=False)
        self.stirrer = self.context.stirrer_for(self.args["vessel"], required=False)
        self.started = self.next_read = self.now()
        self.values: list[float] = []
        self.times: list[float] = []
        self.stopping_at: float | None = None
        if self.scale is not None and self.stirrer is not None:
            self.stirrer.set_stir_speed(self.args["restir_rpm"])
            self.stirrer.start_stirrer()
        self.feedback_message = "weighing the dish"

    def update(self) -> Status:
        if self.scale is None:
            return Status.SUCCESS  # no scale under the dish: the water is what the balance says was added
        now = self.now()
        if self.stopping_at is not None:
            if now - self.stopping_at < SPIN_DOWN_MAX_S and self.stirrer.read_stir_speed().value > SPIN_DOWN_RPM:
                return Status.RUNNING
            return Status.SUCCESS
        if now >= self.next_read:
            self.next_read = now + 0.1
            if now - self.started >= self.START_S:
                reading = self.scale.read_weight()
                if reading.status in (None, "ok"):
                    self.values.append(float(reading.value))
                    self.times.append(now)
        if now - self.started < self.START_S + self.args["dish_weigh_s"]:
            self.progress = (now - self.started, self.START_S + self.args["dish_weigh_s"], "s")
            return Status.RUNNING
        self.progress = None
        if self.values:
            self.set("dish_g", float(np.mean(self.values)))
            self.set("dish_t", float(np.mean(self.times)))  # the mean's time (the fit's abscissa)
        if self.stirrer is None:
            return Status.SUCCESS
        self.stirrer.stop_stirrer()
        self.stopping_at = now
        return Status.RUNNING


class WeighWater(TurbidityPhase):
    """Solubility: the water added so far (``water_g``), by difference on the balance under the water beaker,
    cross-checked against the pours' own readings (:func:`~chembt.procedures.water_by_difference`)."""

    writes: ClassVar[tuple[str, ...]] = ("water_g",)

    def initialise(self) -> None:
        lab = self.context.lab
        source_id = self.args["water_source"] or (lab.reagents.get("water") if lab is not None else None)
        self.source = source_id if (lab is not None and source_id in lab.vessels) else None
        self.balance = None
        if self.source is not None or self.args["balance"] is not None:
            self.balance = self.context.scale_under(self.source, self.args["balance"], required=False)
        self.started = self.now()
        self.feedback_message = "weighing the water added"

    def update(self) -> Status:
        water = self.water_added()
        if water is None:
            return Status.RUNNING
        self.set("water_g", water)
        self.feedback_message = f"{water:.2f} g water added"
        return Status.SUCCESS

    def water_added(self) -> float | None:
        skill = self.skill
        poured = poured_into(skill.read("/pours/total") or {}, self.args["vessel"]).get("water")
        if self.balance is None and self.source is not None and skill.read("/procedure/water_source") is None:
            skill.write(
                "/procedure/water_source",
                {
                    "water_source": "the pours' readings (the dish's scale)",
                    "water_source_why": f"{self.source} stands on no scale",
                },
            )
        source = skill.read("/procedure/water_source")
        if self.balance is None or source is not None:  # only the pours' own (coarser) readings from then on
            source = source or {}
            return source.get("from_water_g", 0.0) + (poured or 0.0) - source.get("from_poured_g", 0.0)
        outcome = read_stable(self, self.balance, self.args["settle_weight_s"], since=self.started)
        if outcome is None:
            return None
        reading, why = outcome
        if reading is None:
            raise DeviceError(f"observe_turbidity: {why}")
        weights = dict(skill.read("/procedure/weights") or {})
        ledger = self.ledger(weights, reading.value, poured)
        agreed = weights.get("water_agreed")  # (water, pours' readings) at the last look where the two agreed
        first = ledger.readings[0]
        if weights.get("start") is None and first.poured_g == 0.0 and first.pour_done_s is None:
            weights["start"] = first.reading_g  # the beaker's first reading, at a look before any pour
            weights["start_from"] = "first reading, before any pour"
        weighing = water_by_difference(
            weights.get("start"), reading.value, poured, self.balance.device_id, agreed, ledger.own_loss_g()
        )
        if weighing.start_reconstructed:  # nobody weighed the beaker before the first pour: from that pour's reading
            weights["start"] = weighing.start_g
            weights["start_from"] = "first pour's reading"
        if weighing.disagreement:
            # the plan set the water beaker down elsewhere (to free the balance): from now on the pours' own readings,
            # carried on from the last look the two agreed at
            since = agreed or (0.0, 0.0)
            skill.write(
                "/procedure/water_source",
                {
                    "water_source": "the pours' readings (the dish's scale)",
                    "water_source_why": weighing.disagreement,
                    "from_water_g": since[0],
                    "from_poured_g": since[1],
                },
            )
            self.event(
                "water_weighing",
                by_difference_g=weighing.by_difference_g,
                poured_g=poured,
                used="pours' readings",
                reason=weighing.disagreement,
            )
        else:
            weights["water_agreed"] = (weighing.water_g, poured or 0.0)
        skill.write("/procedure/weights", weights)
        return weighing.water_g

    def ledger(self, weights: dict, reading_g: float, poured_g: float | None) -> BeakerLedger:
        """The water beaker's readings so far (kept in ``weights["water_readings"]``) with this one added."""
        ledger = BeakerLedger([BeakerReading(*r) for r in weights.get("water_readings") or ()])
        last = self.skill.read("/pours/last") or {}
        done = last.get("done_s") if last.get("vessel") == self.source else None
        ledger.add(BeakerReading(self.now(), float(reading_g), float(poured_g or 0.0), done))
        weights["water_readings"] = [astuple(r) for r in ledger.readings]
        return ledger


class WeighBeaker(WeighWater):
    """Solubility: the balance under the water beaker at the start of the look, just after the pour before it (its
    end-of-look reading is the one just before the next pour), so that the beaker's own evaporation while it stands
    idle through the look is not counted as water poured (:class:`~chembt.procedures.BeakerLedger`). No stable
    reading within ``settle_weight_s``: the look goes on without it."""

    writes = ()

    def update(self) -> Status:
        skill = self.skill
        if self.balance is None or skill.read("/procedure/water_source") is not None:
            return Status.SUCCESS  # the water is not weighed on the balance (or no longer)
        outcome = read_stable(self, self.balance, self.args["settle_weight_s"], since=self.started)
        if outcome is None:
            return Status.RUNNING
        reading, _ = outcome
        if reading is not None:
            weights = dict(skill.read("/procedure/weights") or {})
            poured = poured_into(skill.read("/pours/total") or {}, self.args["vessel"]).get("water")
            self.ledger(weights, reading.value, poured)
            skill.write("/procedure/weights", weights)
        return Status.SUCCESS


def run_fault(vessel: str, exc: InputError) -> DeviceError:
    """What the procedure refused, as the fault that stops the run (it names the dish, not an input file)."""
    return DeviceError(f"observe_turbidity at {vessel}: " + "; ".join(d.message for d in exc.diagnostics))


class JudgeSolubility(TurbidityPhase):
    """Feed the observation to the solubility procedure: SUCCESS once dissolved (the results written), else
    FAILURE ("not yet": one more round) with the next water increment on ``/procedure/next_increment``."""

    reads = ("turbidity", "spread", "cut_short", "water_g", "dish_g", "dish_t", "look_c", "look_t")

    def update(self) -> Status:
        skill, vessel = self.skill, self.args["vessel"]
        turbidity, poured = self.get("turbidity"), self.get("water_g")
        loss = skill.read("/procedure/dish_loss") or DishLoss()
        dish = self.get("dish_g")
        now = self.now()
        read_at, look_at = self.get("dish_t"), self.get("look_t")
        lost = loss.add(
            now if read_at is None else read_at,
            poured,
            dish,
            self.zeroed_at(),
            self.wet_since(),
            look_s=now if look_at is None else look_at,
        )
        skill.write("/procedure/dish_loss", loss)
        water = max(poured - lost, 0.0) if poured > 0 else poured
        proc = skill.read("/procedure/solubility")
        temperature = self.get("look_c")  # the probe at the look that counts
        if proc is None:
            solute = self.solute()
            proc = start_solubility(
                solute.name, solute.mass_g, self.args["threshold"], self.args["estimate"], self.dish_room_g(solute)
            )
            skill.write("/procedure/solute_source", solute.source)
            self.event("solute", solute=solute.name, solute_g=solute.mass_g, **solute.source)
        if len(loss.looks) == len(proc.observations) + 1:  # the fit over every look revises the earlier looks' water
            proc.revise_losses(loss.losses()[:-1])
        try:
            dissolved = proc.observe(
                water,
                turbidity,
                temperature,
                self.get("spread"),
                clearing=bool(self.get("cut_short")),
                evaporated_g=poured - water,
            )
        except InputError as exc:  # readings the search cannot take (the water count went down): a fault of this run
            raise run_fault(vessel, exc) from None
        skill.write("/procedure/solubility", proc)
        skill.history(turbidity)
        self.event(
            "turbidity",
            value=turbidity,
            water_added_g=poured,
            water_in_dish_g=water,
            dish_g=dish,
            loss_rate_g_per_min=round(60.0 * loss.rate_g_per_s, 5),
            loss_se_g=loss.loss_se_at(now if look_at is None else look_at),
            vessel=vessel,
            temperature_c=temperature,
            dissolved=dissolved,
            next_increment_g=proc.next_increment_g,
            phase=proc.phase,
        )
        skill.result("turbidity", round(turbidity, 3))
        if dissolved:
            water_source = skill.read("/procedure/water_source") or {"water_source": "balance, by difference (0.01 g)"}
            result = proc.result() | (skill.read("/procedure/solute_source") or {}) | water_source
            skill.write("/procedure/next_increment", None)
            skill.result("solubility_g_per_100g", result["solubility_g_per_100g"])
            skill.result("temperature_c", result["temperature_c"])
            skill.result("solubility", result)
            skill.result("dissolved", True)
            self.feedback_message = (
                f"dissolved: {result['solute_g']:.2f} g {result['solute']} in {result['water_g']:.2f} g "
                f"water -> {result['solubility_g_per_100g']:.2f} g/100 g"
            )
            return Status.SUCCESS
        if proc.full:
            bound = proc.upper_bound_g_per_100g()
            raise DeviceError(
                f"observe_turbidity: the {vessel} holds no more water ({water:.1f} g in it) and the "
                f"{proc.solute} has not dissolved: its solubility is below {bound:.3g} g per 100 g water; "
                "weigh less solute"
            )
        skill.write("/procedure/next_increment", {"vessel": vessel, "reagent": "water", "g": proc.next_increment_g})
        self.feedback_message = (
            f"turbidity {turbidity:.1f} after {water:.2f} g water: not dissolved, next {proc.next_increment_g:.2f} g"
        )
        return Status.FAILURE

    def zeroed_at(self) -> float | None:
        """When the dish's scale was last tared (the tare skill's ``/scales/zeroed``; None: not seen)."""
        scale = self.context.scale_under(self.args["vessel"], required=False)
        zeroed = self.skill.read("/scales/zeroed") or {}
        return None if scale is None else zeroed.get(scale.device_id)

    def wet_since(self) -> float | None:
        """When the last pour of water into the dish began (the pour's record: its end less its time; None: unknown).
        The dish evaporates from its first water on, over the whole surface: counted from the pour's end, a 10 g
        first dose that took 42 s left 0.25 g of a 100 mL beaker's 70 °C loss uncounted (alum seed 0, truth log)."""
        last = self.skill.read("/pours/last") or {}
        if last.get("target") != self.args["vessel"] or last.get("done_s") is None:
            return None
        if substance(last.get("reagent") or "water").name != "water":
            return None
        return float(last["done_s"]) - float(last.get("time_s") or 0.0)

    def dish_room_g(self, solute) -> float | None:
        """The most water the dish takes with the solute in it: 90 % of its capacity less the solid's volume."""
        lab = self.context.lab
        if lab is None or self.args["vessel"] not in lab.vessels:
            return None
        capacity = lab.vessels[self.args["vessel"]].capacity_ml
        return max(0.9 * capacity - solute.mass_g / substance(solute.name).density_g_per_ml, 0.0)

    def solute(self):
        """The solute and its mass, most precise measurement first (:func:`~chembt.procedures.solute_mass`)."""
        skill, lab, vessel = self.skill, self.context.lab, self.args["vessel"]
        layout = lab.vessels[vessel].contents.solids if lab is not None else {}
        try:
            return solute_mass(
                vessel,
                self.args["solute"],
                self.args["solute_g"],
                skill.read("/procedure/weights") or {},
                poured_into(skill.read("/pours/total") or {}, vessel),
                layout,
            )
        except InputError as exc:
            raise run_fault(vessel, exc) from None


class JudgeRecrystallisation(TurbidityPhase):
    """Feed the observation to the recrystallisation monitor; with ``until``, succeed only once it holds."""

    reads = ("turbidity",)

    def update(self) -> Status:
        skill, turbidity = self.skill, self.get("turbidity")
        monitor = skill.read("/procedure/recrystallisation") or RecrystallisationMonitor(
            clear_threshold=self.args["threshold"]
        )
        temperature = skill.temperature()
        monitor.observe(self.args["phase"], turbidity, temperature, self.now())
        skill.write("/procedure/recrystallisation", monitor)
        skill.history(turbidity)
        self.event(
            "turbidity",
            value=turbidity,
            vessel=self.args["vessel"],
            phase=self.args["phase"],
            temperature_c=temperature,
        )
        skill.result("recrystallisation", monitor.report())
        self.feedback_message = f"turbidity {turbidity:.1f} ({self.args['phase']})"
        return Status.SUCCESS if monitor.satisfies(self.args["until"]) else Status.FAILURE


class JudgeChange(TurbidityPhase):
    """The paper's rule alone: SUCCESS when the change from the previous observation is below ``threshold``."""

    reads = ("turbidity",)

    def update(self) -> Status:
        skill, turbidity = self.skill, self.get("turbidity")
        history = skill.history(turbidity)
        self.event("turbidity", value=turbidity, vessel=self.args["vessel"])
        skill.result("turbidity", round(turbidity, 3))
        change = relative_change(history)
        if change is None:
            return Status.FAILURE
        self.feedback_message = f"turbidity {turbidity:.1f} (change {100 * change:.1f} %)"
        return Status.SUCCESS if change < self.args["threshold"] else Status.FAILURE


# -- measurements ---------------------------------------------------------------------------
def radius_bounds(skill: ObserveTurbidity) -> tuple[int | None, int | None]:
    """The dish's radius in pixels, +-15 %, from the camera's pose and intrinsics (None, None if unknown).

    Bounding the Hough transform to the dish's own size keeps it from locking onto the
    hotplate's rim or the plate around it from one frame to the next.
    """
    lab = skill.context.lab
    if lab is None:
        return None, None
    try:
        camera = skill.backend.camera
        K = camera.intrinsics().K
        T_cam = camera.pose()
    except (RuntimeError, AttributeError, NotImplementedError):  # a camera that does not know where it is
        return None, None
    vessel = lab.vessels[skill.args["vessel"]]
    centre = vessel.pose[:3, 3].copy()
    believed = skill.get("scene").pose(skill.args["vessel"]) if skill.get("scene") is not None else None
    if believed is not None:
        centre = np.asarray(believed)[:3, 3].copy()
    centre[2] += vessel.height_m
    distance = float((np.linalg.inv(T_cam) @ np.r_[centre, 1.0])[2])
    if distance <= 0.05:
        return None, None
    expected = K[0, 0] * vessel.radius_m / distance
    return int(0.85 * expected), int(1.15 * expected) + 1


def save_image(skill: ObserveTurbidity, image, k: int) -> None:
    """Each frame into the record's images/ folder (when the record has a folder)."""
    directory = getattr(skill.context.record, "directory", None)
    if directory is None:
        return
    folder = Path(directory) / "images"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"turbidity_{skill.now():09.2f}_{k}.png"
    cv2.imwrite(str(path), cv2.cvtColor(image.rgb, cv2.COLOR_RGB2BGR))
    skill.event("image", path=str(path), vessel=skill.args["vessel"], origin=list(image.origin))


def dish_region(circle, origin: tuple[int, int]) -> tuple[int, int, int, int]:
    """The full-frame pixels the next frames of a look need: the dish's square and a margin for
    the Hough transform to see its rim (the camera stands still while it looks)."""
    margin = DISH_REGION_MARGIN * circle.radius + 8
    x, y = circle.x + origin[0], circle.y + origin[1]
    return (
        int(x - circle.radius - margin),
        int(y - circle.radius - margin),
        int(x + circle.radius + margin) + 2,
        int(y + circle.radius + margin) + 2,
    )
