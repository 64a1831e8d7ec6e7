"""The solubility procedure: water in increments until the solute dissolves, and the result.

The paper adds fixed 10 g increments and reports solute / water x 100 at the first
observation that stops changing, so its resolution error is up to one increment (and the
increment after dissolution is counted too). This policy does better on three counts:

* Increments adapt. A chemist starts from what the handbook says: with an expected
  solubility (``expected_g_per_100g``, e.g. chembt.chemistry's table at the bench's
  temperature) the first increment is ``prior_fraction`` of the water that would dissolve
  the solute, and the rest comes in steps of ``fine_fraction`` of the water so far, so
  the answer is measured, not assumed, as long as the truth is within the prior's
  margin. Without a prior the increments start small relative to the solute, grow
  geometrically while the turbidity stays saturated, and shrink to the fine steps once
  the turbidity's drop says the solution is close to clear (a little undissolved solid
  clouds the liquid strongly; the turbidity only falls near the end).
* Dissolution is decided the paper's way (successive observations after stirring change
  by less than a threshold), but only on a plateau well below the turbid level, so that
  the flat readings of a saturated, milky slurry are not mistaken for a clear solution.
* An observation counts only once the liquid has stopped clearing (:class:`StirOn`):
  near saturation the last solid dissolves ever more slowly, and a look after a fixed
  stir that still sees it would ask for water the solute does not need (sucrose came out
  4-9 % low). Readings are compared within their own scatter (the frames' standard error:
  a flickering light moves a clear dish's reading by a few %).
* The water is what the balance under the water beaker says left it (weighed by
  difference, 0.01 g), and the answer lies between the water of the last turbid
  observation and that of the first clear one: the midpoint halves the resolution error,
  and the small final increments make that interval short.

Solubility = solute / water x 100 at the measured temperature (g per 100 g water; for a
hydrate such as alum, grams of hydrate per 100 g of added water, the paper's basis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from chembt.chemistry import solubility_g_per_100g as handbook_solubility
from chembt.chemistry import substance
from chembt.errors import InputError


@dataclass(frozen=True)
class IncrementPolicy:
    """How much water to add next."""

    first_fraction: float = 0.1  # first increment, as a fraction of the solute's mass (the most soluble: ~0.2)
    first_min_g: float = 1.0
    first_max_g: float = 10.0  # the paper's fixed increment is the largest first one
    growth: float = 1.5  # while the turbidity stays saturated
    max_increment_g: float = 10.0
    near_drop: float = 0.04  # relative drop from the most turbid observation that says "close"
    fine_fraction: float = 0.03  # once close: this fraction of the water so far
    very_near_drop: float = 0.25  # ... and half of it once the drop is this large
    min_increment_g: float = 1.0  # what a pour on the 1 g scale can still see: asked 0.4 g, it delivered 0.9-4.9 g
    clear_drop: float = 0.5  # a plateau counts as clear only this far below the most turbid reading
    clear_band: float = 2.0  # the clear plateau reaches back to readings within this many thresholds of the last
    clear_fraction: float = 0.1  # ... or this close to it, as a share of the way up to the most turbid reading (the
    # last milligrams of a solution about to clear; a slurry short of water keeps far more solid than that)
    long_plateau: int = (
        3  # ... or flat this many rounds running, very_near_drop below the most turbid reading (a solution
    )
    # never milky; a slowly dissolving slurry drifts a few % lower and is still milky)
    prior_fraction: float = 0.8  # with an expected solubility: the first increment's share of the expected water
    threshold: float = 0.02  # relative change between successive observations that means "no longer changing"
    noise_sigmas: float = 2.5  # ... or within this many standard errors of the two readings (a flickering light)

    def __post_init__(self) -> None:
        if not 0 < self.threshold < 1:
            raise ValueError("threshold must be a fraction between 0 and 1")
        if self.min_increment_g <= 0 or self.growth < 1:
            raise ValueError("increments must be positive and must not shrink while turbid")


@dataclass
class Observation:
    water_g: float
    turbidity: float
    temperature_c: float | None = None
    spread: float = 0.0  # standard error of the turbidity (the frames' scatter / sqrt(n)); 0 when unknown
    clearing: bool = False  # still clearing when the stirring on reached its limit: water enough, given time


@dataclass
class SolubilityProcedure:
    """The state of one solubility measurement: feed it each observation, ask for the next increment."""

    solute: str
    solute_g: float
    policy: IncrementPolicy = field(default_factory=IncrementPolicy)
    observations: list[Observation] = field(default_factory=list)
    expected_g_per_100g: float | None = None
    next_increment_g: float = 0.0
    dissolved: bool = False
    phase: str = "coarse"  # coarse -> fine -> done

    def __post_init__(self) -> None:
        if not (self.solute_g > 0 and math.isfinite(self.solute_g)):
            raise InputError(f"solubility: the solute mass must be positive, got {self.solute_g!r} g")
        p = self.policy
        if self.expected_g_per_100g:
            self.next_increment_g = p.prior_fraction * 100.0 * self.solute_g / self.expected_g_per_100g
            self.phase = "fine"
        else:
            self.next_increment_g = min(max(p.first_fraction * self.solute_g, p.first_min_g), p.first_max_g)

    # -- feeding it -------------------------------------------------------------------
    def observe(
        self,
        water_g: float,
        turbidity: float,
        temperature_c: float | None = None,
        spread: float = 0.0,
        clearing: bool = False,
    ) -> bool:
        """One observation after stirring: total water added so far (g) and the turbidity (with its standard
        error ``spread`` where known; ``clearing``: it was still falling when the stirring on ran out of time).
        True once dissolved."""
        if not (math.isfinite(water_g) and water_g >= 0):
            raise InputError(f"solubility: water added must be a mass >= 0, got {water_g!r}")
        if not math.isfinite(turbidity):
            raise InputError(f"solubility: turbidity must be a number, got {turbidity!r}")
        if self.observations and water_g < self.observations[-1].water_g - 0.05:
            raise InputError(
                f"solubility: water went down from {self.observations[-1].water_g:.2f} g to {water_g:.2f} g "
                "(weighing by difference needs the beaker back on the balance)"
            )
        spread = float(spread) if spread is not None and math.isfinite(spread) and spread > 0 else 0.0
        self.observations.append(Observation(float(water_g), float(turbidity), temperature_c, spread, bool(clearing)))
        self._decide()
        return self.dissolved

    @property
    def peak_turbidity(self) -> float:
        """The most turbid wet observation: the slurry's milky end of the scale.

        A look at the dry solute before any water (the run's reference) is another state (crystals in
        air, not a slurry) and often brighter: measured from it, a milky slurry's flat readings
        already looked a quarter clearer and a long plateau of them was taken for a solution (alum
        seed 2: 17 % high). It counts only while nothing wet was seen.
        """
        wet = [o.turbidity for o in self.observations if o.water_g > 0.0]
        return max(wet) if wet else max(o.turbidity for o in self.observations)

    def drop(self) -> float:
        """Relative drop of the latest turbidity below the most turbid one."""
        peak = self.peak_turbidity
        return (peak - self.observations[-1].turbidity) / max(abs(peak), 1e-9)

    def _flat_for(self, n: int) -> bool:
        """The last ``n`` changes between successive observations were all below the threshold."""
        obs = self.observations
        if len(obs) < n + 1:
            return False
        return all(self._unchanged(a, b) for a, b in zip(obs[-n - 1 : -1], obs[-n:]))

    def _tolerance(self, a: Observation, b: Observation, base: float) -> float:
        """Relative change that two readings may differ by and still be "the same": ``base``, or their noise."""
        return max(base, self.policy.noise_sigmas * math.hypot(a.spread, b.spread) / max(abs(a.turbidity), 1e-9))

    def _unchanged(self, a: Observation, b: Observation) -> bool:
        return abs(b.turbidity - a.turbidity) / max(abs(a.turbidity), 1e-9) < self._tolerance(
            a, b, self.policy.threshold
        )

    def relative_change(self) -> float | None:
        if len(self.observations) < 2:
            return None
        a, b = self.observations[-2].turbidity, self.observations[-1].turbidity
        return abs(b - a) / max(abs(a), 1e-9)

    def _decide(self) -> None:
        p = self.policy
        drop = self.drop()
        flat = len(self.observations) >= 2 and self._unchanged(self.observations[-2], self.observations[-1])
        if (
            flat
            and self.water_added_g > 0
            and (drop >= p.clear_drop or (drop >= p.very_near_drop and self._flat_for(p.long_plateau)))
        ):
            self.dissolved = True
            self.phase = "done"
            self.next_increment_g = 0.0
            return
        water = self.observations[-1].water_g
        if water <= 0.0:
            return  # a look at the dry solute (the turbid reference): the first increment stays as planned
        if self.phase == "coarse" and drop < p.near_drop:
            if len(self.observations) > 1:
                self.next_increment_g = min(self.next_increment_g * p.growth, p.max_increment_g)
            return
        self.phase = "fine"
        fraction = p.fine_fraction * (0.5 if drop >= p.very_near_drop else 1.0)
        self.next_increment_g = max(p.min_increment_g, fraction * water)

    # -- the answer ---------------------------------------------------------------------
    @property
    def water_added_g(self) -> float:
        return self.observations[-1].water_g if self.observations else 0.0

    def water_to_dissolve_g(self) -> float:
        """The water that just dissolves the solute: the midpoint of the interval it lies in."""
        if not self.dissolved:
            raise InputError("solubility: the solute has not dissolved yet")
        clear_at = self._first_clear_index()
        high = self.observations[clear_at].water_g
        low = self.observations[clear_at - 1].water_g if clear_at > 0 else 0.0
        return 0.5 * (low + high)

    def _first_clear_index(self) -> int:
        """The first observation of the final clear plateau."""
        p = self.policy
        obs = self.observations
        final = obs[-1]
        i = len(obs) - 1
        # a clear solution's readings scatter a little more than the rule's step (and than their noise)
        contrast = max(self.peak_turbidity - final.turbidity, 1e-9)
        while i > 0 and (
            abs(obs[i - 1].turbidity - final.turbidity) / max(abs(final.turbidity), 1e-9)
            < self._tolerance(final, obs[i - 1], p.clear_band * p.threshold)
            or (obs[i - 1].turbidity - final.turbidity) / contrast < p.clear_fraction
        ):
            i -= 1
        while i > 0 and obs[i - 1].clearing:  # still clearing at its limit: it would have cleared, given time
            i -= 1
        return i

    def interval_g(self) -> tuple[float, float]:
        """The water the answer lies between (last turbid, first clear)."""
        i = self._first_clear_index()
        return (self.observations[i - 1].water_g if i > 0 else 0.0, self.observations[i].water_g)

    def temperature_c(self) -> float | None:
        temps = [o.temperature_c for o in self.observations if o.temperature_c is not None]
        return sum(temps[-2:]) / len(temps[-2:]) if temps else None

    def result(self) -> dict:
        """What the run reports: solubility (g per 100 g water) and how it was measured."""
        water = self.water_to_dissolve_g()
        low, high = self.interval_g()
        return {
            "solute": self.solute,
            "solute_g": round(self.solute_g, 4),
            "water_g": round(water, 4),
            "water_interval_g": [round(low, 4), round(high, 4)],
            "solubility_g_per_100g": round(solubility_g_per_100g(self.solute_g, water), 4),
            "temperature_c": None if self.temperature_c() is None else round(self.temperature_c(), 2),
            "increments": len(self.observations),
        }


@dataclass
class StirOn:
    """Whether to stir on at the same water before the observation counts: while the turbidity still falls.

    Dissolving slows near saturation (less solid left, less room below saturation), so a
    look after a fixed stir may still see the last solid of a solution that would clear,
    and the procedure would count that water as "not enough" (sucrose came out 4-9 % low).
    A chemist stirs on while the liquid is still clearing: here, while the turbidity falls
    faster than ``min_fall_per_min`` (relative) and by more than the looks' own scatter,
    for at most ``max_total_s`` at this water. Below saturation the fall dies away as the
    slurry nears equilibrium; above it the liquid keeps clearing. The first look at a new
    water stirs on only once the turbidity has begun to drop below the most turbid
    observation, or below the last observation beyond the scatter (a milky slurry needs
    water, not time; one just past saturation clears only a little per stir at first).
    """

    procedure: SolubilityProcedure
    step_s: float = 60.0
    min_fall_per_min: float = 0.012
    noise_sigmas: float = 2.0
    max_total_s: float = 900.0
    first_fall: float = 0.01  # the first look at a new water stirs on when it is this much clearer than the last one
    looks: list[tuple[float, float, float]] = field(default_factory=list)  # (time s, turbidity, standard error)
    stirred_s: float = 0.0
    cut_short: bool = False  # the limit came while it was still clearing

    def more_stirring(self, turbidity: float, time_s: float, standard_error: float = 0.0) -> float:
        """Seconds to stir on before looking again (0: the look counts, as it is)."""
        self.looks.append((float(time_s), float(turbidity), max(float(standard_error), 0.0)))
        if len(self.looks) == 1:
            proc = self.procedure
            if not proc.observations:
                return 0.0
            peak = max(proc.peak_turbidity, turbidity)
            clearing = (peak - turbidity) / max(abs(peak), 1e-9) > proc.policy.near_drop or self._fell_since_last_water(
                proc.observations[-1], turbidity, standard_error
            )
        else:
            # the fall since the last look, or since the one before it (two steps see a slow fall through the scatter)
            clearing = any(
                self._falling(self.looks[-1 - back], self.looks[-1]) for back in (1, 2) if len(self.looks) > back
            )
        at_limit = self.stirred_s + 1e-9 >= self.max_total_s
        if at_limit and len(self.looks) > 1:
            # the whole limit spent clearing: still falling, or fallen to near the clear level (a slurry's fall dies away)
            proc = self.procedure
            peak = max(proc.peak_turbidity, turbidity) if proc.observations else turbidity
            self.cut_short = clearing or (peak - turbidity) / max(abs(peak), 1e-9) >= proc.policy.clear_drop
        if not clearing or at_limit:
            return 0.0
        step = min(self.step_s, self.max_total_s - self.stirred_s)
        self.stirred_s += step
        return step

    def _fell_since_last_water(self, last: Observation, turbidity: float, standard_error: float) -> bool:
        """The first look at this water is clearer than the last observation, beyond the looks' scatter.

        A slurry whose turbidity saturates keeps looking milky until most of its solid has gone:
        just past saturation one stir clears it by a percent or two (sucrose seed 0: 147.0 to 144.2
        with 5 % more water than it needed, then 130, 92, 59 on stirring on), far less than the
        drop from the most turbid reading that says "close". A look against the dry solute does
        not count (another state, crystals in air).
        """
        if last.water_g <= 0.0:
            return False
        fall = last.turbidity - turbidity
        return fall / max(abs(last.turbidity), 1e-9) > self.first_fall and fall > self.noise_sigmas * math.hypot(
            last.spread, max(float(standard_error), 0.0)
        )

    def _falling(self, earlier: tuple[float, float, float], later: tuple[float, float, float]) -> bool:
        (t0, v0, e0), (t1, v1, e1) = earlier, later
        fall = v0 - v1
        minutes = max(t1 - t0, 1e-6) / 60.0
        return fall / max(abs(v0), 1e-9) / minutes > self.min_fall_per_min and fall > self.noise_sigmas * math.hypot(
            e0, e1
        )


def solubility_g_per_100g(solute_g: float, water_g: float) -> float:
    """solute / water x 100."""
    if water_g <= 0:
        raise InputError(f"solubility: no water was added ({water_g:g} g)")
    return 100.0 * solute_g / water_g


def error_pct(measured: float, literature: float) -> float:
    return 100.0 * abs(measured - literature) / literature


def start_solubility(
    solute: str, solute_g: float, temperature_c: float | None, threshold: float, prior: bool
) -> SolubilityProcedure:
    """A solubility procedure for ``solute_g`` of ``solute``; with ``prior``, started near the handbook's figure."""
    expected = None
    if prior:
        try:  # the handbook's figure at the bench's temperature: where the fine search starts
            expected = handbook_solubility(solute, temperature_c if temperature_c is not None else 20.0)
        except InputError:
            expected = None
    return SolubilityProcedure(
        substance(solute).name, solute_g, IncrementPolicy(threshold=threshold), expected_g_per_100g=expected
    )


def with_literature(result: dict) -> dict:
    """The solubility result with the handbook's figure at its temperature and the error against it (None where unknown)."""
    literature = error = None
    try:
        temperature = result["temperature_c"] if result.get("temperature_c") is not None else 20.0
        literature = handbook_solubility(result["solute"], temperature)
        error = round(error_pct(result["solubility_g_per_100g"], literature), 3)
        literature = round(literature, 3)
    except InputError:  # no table for this solute, or a temperature outside it
        pass
    return {**result, "literature_g_per_100g": literature, "error_pct": error}


def relative_change(history: list[float]) -> float | None:
    """The paper's rule: relative change of the last observation from the one before (None: fewer than two)."""
    if len(history) < 2:
        return None
    return abs(history[-1] - history[-2]) / max(abs(history[-2]), 1e-9)
