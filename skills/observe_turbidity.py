"""observe_turbidity: look at the dish, measure its turbidity, and say whether the solute dissolved.

The camera is above the dish (the planner's view configuration). After the stirring
bubbles have gone (``settle_s``) the skill takes ``frames`` images, measures each
(:mod:`chembt.perception.turbidity`: Hough dish, square region, mean HSV V) and averages
them (the first image is a whole frame, the others only the region around the dish it
found there, as a camera's ROI readout gives it), then:

* ``procedure="solubility"`` (the loop's condition): weighs the water added so far by
  difference on the balance under the water beaker (cross-checked against the pours' own
  readings: when the two disagree, the beaker is not on the balance any more and the
  pours' readings are used from then on, as the result's ``water_source`` says), feeds the observation to the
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

Every value goes to the run record, and each image too when the record has a folder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from py_trees.common import Status

from chembt.bt.skill import Param, Skill, SkillManifest  # noqa: I001
from chembt.chemistry import solubility_g_per_100g, substance
from chembt.errors import DeviceError, InputError
from chembt.perception.turbidity import measure_turbidity
from chembt.procedures import IncrementPolicy, RecrystallisationMonitor, SolubilityProcedure, error_pct
from chembt.procedures.solubility import StirOn
from chembt.procedures.weighing import solid_by_difference
from skills.weigh import read_stable

FRAME_PERIOD_S = 0.2
DISH_REGION_MARGIN = 0.25  # of the dish's radius, around its square, in the frames after a look's first
SPIN_DOWN_RPM = 50.0  # the stirrer's reading below which the bar has stopped
SPIN_DOWN_MAX_S = 15.0
PROCEDURES = ("solubility", "recrystallisation", "none")
WATER_AGREEMENT_G = 3.0  # the balance's difference and the pours' 1 g readings agree within this (a few digits) ...
WATER_AGREEMENT_SHARE = 0.25  # ... or this share of what was poured (a small spill, a drop on the lip)


def start_solubility(solute: str, solute_g: float, temperature_c: float | None, threshold: float,
                     prior: bool) -> SolubilityProcedure:
    """A solubility procedure for ``solute_g`` of ``solute``; with ``prior``, started near the handbook's figure."""
    expected = None
    if prior:
        try:  # the handbook's figure at the bench's temperature: where the fine search starts
            expected = solubility_g_per_100g(solute, temperature_c if temperature_c is not None else 20.0)
        except InputError:
            expected = None
    return SolubilityProcedure(substance(solute).name, solute_g, IncrementPolicy(threshold=threshold),
                               expected_g_per_100g=expected)


def with_literature(result: dict) -> dict:
    """The solubility result with the handbook's figure at its temperature and the error against it (None where unknown)."""
    literature = error = None
    try:
        temperature = result["temperature_c"] if result.get("temperature_c") is not None else 20.0
        literature = solubility_g_per_100g(result["solute"], temperature)
        error = round(error_pct(result["solubility_g_per_100g"], literature), 3)
        literature = round(literature, 3)
    except InputError:  # no table for this solute, or a temperature outside it
        pass
    return {**result, "literature_g_per_100g": literature, "error_pct": error}


class ObserveTurbidity(Skill):
    manifest = SkillManifest(
        name="observe_turbidity",
        description="measure the dish's turbidity from the camera; succeed once dissolved",
        parameters={
            "vessel": Param("vessel", "the dish looked at"),
            "q": Param("json", "the view configuration (planner data)", default=None),
            "threshold": Param("number", "relative change between observations that means dissolved", default=0.02,
                               minimum=1e-4, maximum=0.5),
            "frames": Param("integer", "images averaged per observation", default=5, minimum=1, maximum=50),
            "settle_s": Param("time", "wait for the stirring bubbles to go", default=3.0, minimum=0.0),
            "procedure": Param("text", "what the observation is for", default="solubility", choices=PROCEDURES),
            "phase": Param("text", "recrystallisation: heating, hot or cooling", default="hot"),
            "until": Param("text", "recrystallisation: succeed only once 'dissolved' or 'crystals'", default=None),
            "solute": Param("text", "the solute (default: the solid in the dish per the layout)", default=None),
            "solute_g": Param("mass", "the solute's mass (default: what was poured, else the layout's)", default=None,
                              minimum=0.0),
            "water_source": Param("vessel", "the water beaker weighed by difference", default=None),
            "balance": Param("device", "the balance under the water beaker (default: the lab's)", default=None),
            "settle_weight_s": Param("time", "longest wait for a stable balance reading", default=10.0, minimum=0.2),
            "restir_s": Param("time", "solubility: stir this much more while the turbidity still falls", default=60.0,
                              minimum=0.0),
            "restir_rpm": Param("speed", "solubility: speed of that stirring (fast: the last solid dissolves slowly)",
                                default=1200.0, minimum=50.0, maximum=1700.0),
            "max_restirs": Param("integer", "solubility: at most this many extra stirs per observation", default=12,
                                 minimum=0, maximum=100),
            "prior": Param("bool", "start the fine increments near the handbook's solubility (chembt.chemistry)", default=True),
        },
        requires=("camera",),
        reads=("/procedure/solubility", "/procedure/recrystallisation", "/procedure/weights", "/pours/total",
               "/pours/last", "/turbidity/history", "/procedure/solute_source", "/procedure/water_source"),
        writes=("/procedure/solubility", "/procedure/recrystallisation", "/procedure/next_increment", "/procedure/solute_source",
                "/procedure/water_source",
                "/procedure/weights", "/turbidity/history", "/results/turbidity", "/results/solubility_g_per_100g",
                "/results/temperature_c", "/results/solubility", "/results/literature_g_per_100g", "/results/error_pct",
                "/results/recrystallisation", "/results/dissolved"),
        pddl_action="observe_turbidity",
    )

    def initialise(self) -> None:
        self.stage = "settle"
        self.stage_at = self.now()
        self.values: list[float] = []
        self._frame_at = -1.0
        self._dish_region: tuple[int, int, int, int] | None = None
        self.stir_on: StirOn | None = None
        self.spread = 0.0
        self.restirs = 0
        self.stirrer = None
        if self.args["procedure"] == "solubility" and self.args["max_restirs"] > 0:
            try:
                self.stirrer = self.backend.hotplate()
            except Exception:  # no stirrer in this lab: observe as it is
                self.stirrer = None
        self.feedback_message = f"waiting {self.args['settle_s']:g} s for the bubbles to go"

    def update(self) -> Status:
        now = self.now()
        if self.stage == "settle":
            if now - self.stage_at < self.args["settle_s"]:
                return Status.RUNNING
            self.stage, self.stage_at = "frames", now
        if self.stage == "frames":
            if now < self._frame_at:
                return Status.RUNNING
            self._frame_at = now + FRAME_PERIOD_S
            camera = self.backend.camera
            image = camera.capture() if self._dish_region is None else camera.capture_region(*self._dish_region)
            lo, hi = self._radius_bounds()
            m = measure_turbidity(image.rgb, stamp=image.stamp, min_radius_px=lo, max_radius_px=hi)
            self.values.append(m.value)
            self._save(image, len(self.values))
            if self._dish_region is None:
                self._dish_region = dish_region(m.circle, image.origin)
            if len(self.values) < self.args["frames"]:
                return Status.RUNNING
            self._dish_region = None  # the next look finds the dish in a whole frame again
            value = float(np.mean(self.values))
            # the frames' scatter (a flickering light, sensor noise): how far apart two looks may be and still agree
            spread = float(np.std(self.values, ddof=1) / np.sqrt(len(self.values))) if len(self.values) > 1 else 0.0
            self.values = []
            if self._still_dissolving(value, spread, now):
                # the same water, still clearing: stir on rather than add water (not at equilibrium yet)
                self.restirs += 1
                self.stirrer.set_stir_speed(self.args["restir_rpm"])
                self.stirrer.start_stirrer()
                self.event("restir", value=value, restirs=self.restirs, seconds=self.args["restir_s"])
                self.feedback_message = f"turbidity {value:.1f} still falling: stirring {self.args['restir_s']:g} s more"
                self.stage, self.stage_at = "restir", now
                return Status.RUNNING
            self.turbidity, self.spread = value, spread
            self.stage, self.stage_at = "weigh", now
        if self.stage == "restir":
            if now - self.stage_at < self.args["restir_s"]:
                return Status.RUNNING
            self.stirrer.stop_stirrer()
            self.stage, self.stage_at = "spin down", now
        if self.stage == "spin down":
            # the bubbles go once the bar has stopped: wait for the stirrer's own reading (a fast stir takes seconds)
            if now - self.stage_at < SPIN_DOWN_MAX_S and self.stirrer.read_stir_speed().value > SPIN_DOWN_RPM:
                return Status.RUNNING
            self.stage, self.stage_at = "settle", now
            return Status.RUNNING
        if self.args["procedure"] == "solubility":
            return self._solubility()
        if self.args["procedure"] == "recrystallisation":
            return self._recrystallisation()
        return self._plain()

    def _radius_bounds(self) -> tuple[int | None, int | None]:
        """The dish's radius in pixels, +-15 %, from the camera's pose and intrinsics (None, None if unknown).

        Bounding the Hough transform to the dish's own size keeps it from locking onto the
        hotplate's rim or the plate around it from one frame to the next.
        """
        lab = self.context.lab
        if lab is None:
            return None, None
        try:
            camera = self.backend.camera
            K = camera.intrinsics().K
            T_cam = camera.pose()
        except Exception:
            return None, None
        vessel = lab.vessels[self.args["vessel"]]
        centre = vessel.pose[:3, 3].copy()
        scene = getattr(self.context, "scene", None)
        poses = getattr(scene, "poses", None) if scene is not None else None
        if poses and self.args["vessel"] in poses:
            centre = np.asarray(poses[self.args["vessel"]])[:3, 3].copy()
        centre[2] += vessel.height_m
        distance = float((np.linalg.inv(T_cam) @ np.r_[centre, 1.0])[2])
        if distance <= 0.05:
            return None, None
        expected = K[0, 0] * vessel.radius_m / distance
        return int(0.85 * expected), int(1.15 * expected) + 1

    def _still_dissolving(self, value: float, spread: float, now: float) -> bool:
        """Stir on instead of adding water? Yes while the turbidity at the same water still falls
        (:class:`~chembt.procedures.solubility.StirOn`: a look too early near saturation sees the
        last solid of a solution that would clear, and would ask for water that is not needed)."""
        if self.stirrer is None:
            return False
        if self.stir_on is None:
            proc = self.read("/procedure/solubility")
            if proc is None:
                return False
            self.stir_on = StirOn(proc, step_s=self.args["restir_s"],
                                  max_total_s=self.args["restir_s"] * self.args["max_restirs"])
        return self.stir_on.more_stirring(value, now, spread) > 0

    # -- the three uses --------------------------------------------------------------------
    def _history(self) -> list[float]:
        history = list(self.read("/turbidity/history") or [])
        history.append(self.turbidity)
        self.write("/turbidity/history", history)
        return history

    def _plain(self) -> Status:
        history = self._history()
        self.event("turbidity", value=self.turbidity, vessel=self.args["vessel"])
        self.result("turbidity", round(self.turbidity, 3))
        if len(history) < 2:
            return Status.FAILURE
        change = abs(history[-1] - history[-2]) / max(abs(history[-2]), 1e-9)
        self.feedback_message = f"turbidity {self.turbidity:.1f} (change {100 * change:.1f} %)"
        return Status.SUCCESS if change < self.args["threshold"] else Status.FAILURE

    def _solubility(self) -> Status:
        water = self._water_added()
        if water is None:
            return Status.RUNNING
        proc = self.read("/procedure/solubility")
        temperature = self._temperature()
        if proc is None:
            solute, solute_g, source = self._solute_measured()
            proc = start_solubility(solute, solute_g, temperature, self.args["threshold"], self.args["prior"])
            self.write("/procedure/solute_source", source)
            self.event("solute", solute=solute, solute_g=solute_g, **source)
        dissolved = proc.observe(water, self.turbidity, temperature, self.spread,
                                 clearing=self.stir_on is not None and self.stir_on.cut_short)
        self.write("/procedure/solubility", proc)
        self._history()
        self.event("turbidity", value=self.turbidity, water_added_g=water, vessel=self.args["vessel"],
                   temperature_c=temperature, dissolved=dissolved, next_increment_g=proc.next_increment_g, phase=proc.phase)
        self.result("turbidity", round(self.turbidity, 3))
        if dissolved:
            water_source = self.read("/procedure/water_source") or {"water_source": "balance, by difference (0.01 g)"}
            result = with_literature(proc.result()) | (self.read("/procedure/solute_source") or {}) | water_source
            self.write("/procedure/next_increment", None)
            self.result("solubility_g_per_100g", result["solubility_g_per_100g"])
            for key in ("literature_g_per_100g", "error_pct"):
                self.result(key, result[key])
            self.result("temperature_c", result["temperature_c"])
            self.result("solubility", result)
            self.result("dissolved", True)
            self.feedback_message = (f"dissolved: {result['solute_g']:.2f} g {result['solute']} in {result['water_g']:.2f} g water "
                                     f"-> {result['solubility_g_per_100g']:.2f} g/100 g")
            return Status.SUCCESS
        self.write("/procedure/next_increment", {"vessel": self.args["vessel"], "reagent": "water", "g": proc.next_increment_g})
        self.feedback_message = (f"turbidity {self.turbidity:.1f} after {water:.2f} g water: not dissolved, "
                                 f"next {proc.next_increment_g:.2f} g")
        return Status.FAILURE

    def _recrystallisation(self) -> Status:
        monitor = self.read("/procedure/recrystallisation") or RecrystallisationMonitor(clear_threshold=self.args["threshold"])
        temperature = self._temperature()
        monitor.observe(self.args["phase"], self.turbidity, temperature, self.now())
        self.write("/procedure/recrystallisation", monitor)
        self._history()
        self.event("turbidity", value=self.turbidity, vessel=self.args["vessel"], phase=self.args["phase"],
                   temperature_c=temperature)
        report = monitor.report()
        self.result("recrystallisation", report)
        until = self.args["until"]
        if until == "dissolved" and not report["dissolved_hot"]:
            return Status.FAILURE
        if until == "crystals" and not report["crystals_observed"]:
            return Status.FAILURE
        self.feedback_message = f"turbidity {self.turbidity:.1f} ({self.args['phase']})"
        return Status.SUCCESS

    # -- measurements -------------------------------------------------------------------------
    def _water_added(self) -> float | None:
        """Water added so far (g): by difference on the balance when the water beaker stands on it."""
        lab = self.context.lab
        source_id = self.args["water_source"] or (lab.reagents.get("water") if lab is not None else None)
        source = lab.vessels.get(source_id) if (lab is not None and source_id) else None
        balance = None
        devices = getattr(self.backend, "devices", {}) or {}
        if source is not None and source.support in devices:
            balance = devices[source.support]
        elif self.args["balance"] is not None:
            balance = self.context.device(self.args["balance"], "balance")
        recorded = self._poured_water()
        poured = recorded or 0.0
        if balance is None or self.read("/procedure/water_source") is not None:
            return poured  # only the pours' own (coarser) readings
        outcome = read_stable(self, balance, self.args["settle_weight_s"], since=self.stage_at)
        if outcome is None:
            return None
        reading, why = outcome
        if reading is None:
            raise DeviceError(f"observe_turbidity: {why}")
        weights = dict(self.read("/procedure/weights") or {})
        if "start" not in weights:
            # nobody weighed the beaker before the first pour: reconstruct it from that pour's reading
            weights["start"] = reading.value + poured
            weights["start_from"] = "first pour's reading"
            self.write("/procedure/weights", weights)
        by_difference = max(weights["start"] - reading.value, 0.0)
        if recorded is not None and abs(by_difference - poured) > max(WATER_AGREEMENT_G, WATER_AGREEMENT_SHARE * poured):
            # the balance no longer sees what the pours poured (the plan set the water beaker down elsewhere, to free
            # the balance): from now on the pours' own readings, and the result says so
            why = (f"the balance's difference ({by_difference:.2f} g) disagrees with the pours' readings ({poured:.2f} g): "
                   f"the water beaker is not on {balance.device_id}")
            self.write("/procedure/water_source", {"water_source": "the pours' readings (the dish's scale)", "water_source_why": why})
            self.event("water_weighing", by_difference_g=by_difference, poured_g=poured, used="pours' readings", reason=why)
            return poured
        return by_difference

    def _poured_water(self) -> float | None:
        """What the pours of water into the vessel read in all (None: no such pour left its reading)."""
        totals = self.read("/pours/total") or {}
        readings = [g for (target, reagent), g in totals.items() if target == self.args["vessel"] and reagent == "water"]
        return float(sum(readings)) if readings else None

    def _solute(self) -> tuple[str, float]:
        return self._solute_measured()[:2]

    def _solute_measured(self) -> tuple[str, float, dict]:
        """The solute, its mass (g) and where that mass came from, most precise first: the
        ``solute_g`` argument, the stock weighed by difference on the balance (0.01 g),
        the pours' own readings on the scale under the dish (the IKA's 1 g), the layout."""
        lab = self.context.lab
        name = self.args["solute"]
        totals = self.read("/pours/total") or {}
        solids = {r: g for (t, r), g in totals.items() if t == self.args["vessel"] and r != "water"}
        if name is None and solids:
            name = max(solids, key=solids.get)
        if name is None and lab is not None:
            contents = lab.vessels[self.args["vessel"]].contents.solids
            if contents:
                name = max(contents, key=contents.get)
        if name is None:
            raise DeviceError(f"observe_turbidity: which solute is in {self.args['vessel']}? (none poured, none in the layout)")
        name = substance(name).name
        # poured under the XDL's reagent name ("potassium alum"), looked up by the substance's ("alum")
        poured = {substance(r).name: g for r, g in solids.items()}.get(name)
        weighed = {substance(r).name: w for r, w in solid_by_difference(self.read("/procedure/weights") or {}).items()}.get(name)
        if self.args["solute_g"] is not None:
            return name, float(self.args["solute_g"]), {"solute_source": "solute_g argument"}
        if weighed is not None and weighed.mass_g > 0:
            return name, weighed.mass_g, {"solute_source": "balance, by difference (0.01 g)", "solute_before_g": weighed.before_g,
                                          "solute_after_g": weighed.after_g,
                                          "solute_pour_reading_g": None if poured is None else round(poured, 3)}
        if poured:
            return name, float(poured), {"solute_source": "pour reading (the scale under the dish)"}
        layout = {substance(k).name: v for k, v in lab.vessels[self.args["vessel"]].contents.solids.items()}.get(name) if lab else None
        if layout:
            return name, float(layout), {"solute_source": "lab layout"}
        raise DeviceError(f"observe_turbidity: how much {name} is in {self.args['vessel']}? (give solute_g)")

    def _temperature(self) -> float | None:
        try:
            return float(self.backend.hotplate().read_probe_temperature().value)
        except Exception:  # a lab without a probe: the result says so (None)
            return None

    def _save(self, image, k: int) -> None:
        directory = getattr(self.context.record, "directory", None)
        if directory is None:
            return
        import cv2

        folder = Path(directory) / "images"
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"turbidity_{self.now():09.2f}_{k}.png"
        cv2.imwrite(str(path), cv2.cvtColor(image.rgb, cv2.COLOR_RGB2BGR))
        self.event("image", path=str(path), vessel=self.args["vessel"], origin=list(image.origin))


def dish_region(circle, origin: tuple[int, int]) -> tuple[int, int, int, int]:
    """The full-frame pixels the next frames of a look need: the dish's square and a margin for
    the Hough transform to see its rim (the camera stands still while it looks)."""
    margin = DISH_REGION_MARGIN * circle.radius + 8
    x, y = circle.x + origin[0], circle.y + origin[1]
    return (int(x - circle.radius - margin), int(y - circle.radius - margin),
            int(x + circle.radius + margin) + 2, int(y + circle.radius + margin) + 2)
