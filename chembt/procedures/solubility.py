"""The solubility procedure: water in increments until the solute dissolves, and the result.

The paper adds fixed 10 g increments and reports solute / water x 100 at the first
observation that stops changing, so its resolution error is up to one increment (and the
increment after dissolution is counted too). This policy does better, and it is blind: no
step of it reads a handbook solubility.

* Increments adapt to what the camera sees. Without an estimate the first increment is
  small relative to the solute, the increments grow geometrically while the turbidity stays
  saturated (a milky slurry: far from the end) and shrink once the turbidity falls below the
  most turbid reading, the more the closer it is to clear (``fine_fractions``: a share of the
  water so far, at least the smallest dose a pour still makes). A chemist's estimate
  (``estimate_g_per_100g``, written in the experiment, see :func:`start_solubility`) only
  skips the coarse search: the first increment is ``estimate_fraction`` of the water it
  implies, the fine steps follow, and the answer is still measured.
* Dissolution is decided the paper's way (successive observations after stirring change
  by less than a threshold), but only on a plateau well below the turbid level, so that
  the flat readings of a saturated, milky slurry are not mistaken for a clear solution.
* An observation counts only once the liquid has stopped clearing (:class:`StirOn`):
  near saturation the last solid dissolves ever more slowly, and a look after a fixed
  stir that still sees it would ask for water the solute does not need (sucrose came out
  4-9 % low). Readings are compared within their own scatter (the frames' standard error:
  a flickering light moves a clear dish's reading by a few %).
* The water is what the dish holds at each look: what the balance under the water beaker
  says left it (weighed by difference, 0.01 g), less what evaporated from the open dish
  where the caller measured that (``evaporated_g``). The answer lies between the water of
  the last turbid observation and that of the first clear one. Within that interval the end
  point is where the turbidity's fall over the last two turbid observations reaches the
  clear level (the solid left falls linearly with the water added; the camera's response to
  a little solid is linear too), else the interval's midpoint. That extrapolation also puts
  the end past the point where the last crystals drop below the camera's detection floor.
* The dish bounds the search (``max_water_g``): a solute that has not dissolved in all the
  water the dish holds is reported as such, with the upper bound of its solubility.

Solubility = solute / water x 100 at the temperature the probe measured at the end point
(g per 100 g water; for a hydrate such as alum, grams of hydrate per 100 g of added water,
the paper's basis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from chembt.chemistry import substance
from chembt.errors import InputError


@dataclass(frozen=True)
class IncrementPolicy:
    """How much water to add next."""

    first_fraction: float = 1.0 / 3.0  # first increment, as a share of the solute's mass: the water the most
    # soluble solute a lab meets (300 g per 100 g) needs
    first_min_g: float = 1.0
    first_max_g: float = 10.0  # the paper's fixed increment is the largest first one
    growth: float = 1.5  # while the turbidity stays saturated ...
    coarse_fraction: float = 0.08  # ... up to this share of the water so far (a milky slurry says nothing of how
    # close the end is: the turbidity falls only over the last few grams of solid, a few % of the water)
    max_increment_g: float = 10.0
    step_solid_g: float = 1.0  # at most this much solid dissolved by one step (the fall of a milky dish spans a few g)
    near_drop: float = 0.015  # relative drop from the most turbid observation that says "close"
    # once close: the next increment as a share of the water so far, by how far the turbidity has fallen from the
    # most turbid reading (below very_near_drop, below clear_drop, beyond it): the closer, the finer
    fine_fractions: tuple[float, float, float] = (0.06, 0.04, 0.02)
    very_near_drop: float = 0.25
    min_increment_g: float = 1.0  # what a pour on the 1 g scale can still see: asked 0.4 g, it delivered 0.9-4.9 g
    clear_drop: float = 0.5  # a plateau counts as clear only this far below the most turbid reading
    clear_band: float = 1.0  # the clear plateau reaches back to readings within this many thresholds of the last
    clear_fraction: float = 0.01  # ... or this close to it, as a share of the way up to the most turbid reading (the
    # last milligrams of a solution about to clear; a slurry short of water keeps far more solid than that)
    long_plateau: int = (
        3  # ... or flat this many rounds running, very_near_drop below the most turbid reading (a solution
    )
    # never milky; a slowly dissolving slurry drifts a few % lower and is still milky)
    plateau_slope_share: float = 0.25  # a long plateau falls at most this share of the mean fall before it
    clear_slope_share: float = 1.0  # a flat pair of looks past clear_drop is clear only if it falls, per gram of water,
    # slower than the mean since the most turbid look: a slurry's solid falls by the solubility's share of each gram
    # and the camera's opacity saturates when milky, so near its end a slurry falls at least as fast as on average
    # (alum panda7 seed 0: 3.1 a gram against 2.3, 0.2 g undissolved, 5.8 % high); a clear solution only drifts with
    # the dilution (KNO3 25 °C seed 0: 2.0 against 3.2). A pair is flat by its change alone: 0.16 g of water apart,
    # a slurry's looks differ by 1 %
    estimate_fraction: float = 0.8  # with the chemist's estimate: the first increment's share of the water it implies
    extrapolate_min_g: float = 0.5  # ... through two turbid looks at least this much water apart (half the smallest
    # dose): a hot dish's dose can just make up what evaporated, and two looks at nearly the same water (the slurry
    # still dissolving with time) make a nearly flat line that throws the end far out (alum 70 °C seed 0 in a 100 mL
    # beaker: looks 0.34 g apart, the end at 22.77 g for the truth's 21.67 g, 4.8 % low)
    linear_below: float = 0.97  # the end point is extrapolated from turbid readings this far up the scale at most
    informative_below: float = 0.9  # ... and only where the last turbid one is below this share of it: a milky look
    # just before the first clear one says only that one step dissolved the whole fall (alum at 70 °C, a 3.6 g
    # dose that came out 10.4 g: 143 then 58, extrapolated through two milky looks to the interval's far end)
    threshold: float = 0.02  # relative change between successive observations that means "no longer changing"
    noise_sigmas: float = 2.5  # ... or within this many standard errors of the two readings (a flickering light)

    def __post_init__(self) -> None:
        if not 0 < self.threshold < 1:
            raise ValueError("threshold must be a fraction between 0 and 1")
        if self.min_increment_g <= 0 or self.growth < 1:
            raise ValueError("increments must be positive and must not shrink while turbid")
        if len(self.fine_fractions) != 3 or not all(f > 0 for f in self.fine_fractions):
            raise ValueError("fine_fractions: three positive shares of the water so far")


@dataclass
class Observation:
    water_g: float  # the water in the dish at the look (added, less what evaporated where that is known)
    turbidity: float
    temperature_c: float | None = None
    spread: float = 0.0  # standard error of the turbidity (the frames' scatter / sqrt(n)); 0 when unknown
    clearing: bool = False  # still clearing when the stirring on reached its limit: water enough, given time
    evaporated_g: float = 0.0  # what had evaporated from the dish by then (already taken off water_g)


@dataclass
class SolubilityProcedure:
    """The state of one solubility measurement: feed it each observation, ask for the next increment."""

    solute: str
    solute_g: float
    policy: IncrementPolicy = field(default_factory=IncrementPolicy)
    observations: list[Observation] = field(default_factory=list)
    estimate_g_per_100g: float | None = None  # the chemist's estimate (the experiment's), never a handbook's
    max_water_g: float | None = None  # the most water the dish holds with this solute in it
    next_increment_g: float = 0.0
    dissolved: bool = False
    full: bool = False  # the dish holds no more water and the solute has not dissolved
    phase: str = "coarse"  # coarse -> fine -> done (or full)

    def __post_init__(self) -> None:
        if not (self.solute_g > 0 and math.isfinite(self.solute_g)):
            raise InputError(f"solubility: the solute mass must be positive, got {self.solute_g!r} g")
        if self.estimate_g_per_100g is not None and not (
            math.isfinite(self.estimate_g_per_100g) and self.estimate_g_per_100g > 0
        ):
            raise InputError(
                f"solubility: the estimate must be a positive g per 100 g water, got {self.estimate_g_per_100g!r}"
            )
        p = self.policy
        if self.estimate_g_per_100g:
            self.next_increment_g = max(
                p.min_increment_g, p.estimate_fraction * 100.0 * self.solute_g / self.estimate_g_per_100g
            )
            self.phase = "fine"
        else:
            self.next_increment_g = min(max(p.first_fraction * self.solute_g, p.first_min_g), p.first_max_g)
        self._bound_by_dish(0.0)

    # -- feeding it -------------------------------------------------------------------
    def observe(
        self,
        water_g: float,
        turbidity: float,
        temperature_c: float | None = None,
        spread: float = 0.0,
        clearing: bool = False,
        evaporated_g: float = 0.0,
    ) -> bool:
        """One observation after stirring: water in the dish (g) and the turbidity (with its standard
        error ``spread`` where known; ``clearing``: it was still falling when the stirring on ran out of time;
        ``evaporated_g``: what had evaporated by then, already taken off ``water_g``). True once dissolved."""
        if not (math.isfinite(water_g) and water_g >= 0):
            raise InputError(f"solubility: water added must be a mass >= 0, got {water_g!r}")
        if not math.isfinite(turbidity):
            raise InputError(f"solubility: turbidity must be a number, got {turbidity!r}")
        evaporated_g = float(evaporated_g) if evaporated_g and math.isfinite(evaporated_g) else 0.0
        if self.observations and water_g + evaporated_g < self.water_poured_g - 0.05:
            raise InputError(
                f"solubility: water added went down from {self.water_poured_g:.2f} g to "
                f"{water_g + evaporated_g:.2f} g (weighing by difference needs the beaker back on the balance)"
            )
        spread = float(spread) if spread is not None and math.isfinite(spread) and spread > 0 else 0.0
        self.observations.append(
            Observation(float(water_g), float(turbidity), temperature_c, spread, bool(clearing), evaporated_g)
        )
        self._decide()
        return self.dissolved

    def revise_losses(self, losses_g: list[float]) -> None:
        """The water lost by each look so far as a later fit says (:class:`~chembt.procedures.DishLoss` refits over
        every look): each observation's water becomes what was poured by then less that loss. A list that is not
        one loss per observation is refused (the looks and the losses must be the same)."""
        if len(losses_g) != len(self.observations):
            raise InputError(
                f"solubility: {len(losses_g)} losses for {len(self.observations)} observations (one per look)"
            )
        for k, (o, lost) in enumerate(zip(self.observations, losses_g)):
            poured = o.water_g + o.evaporated_g
            lost = min(max(float(lost), 0.0), poured) if math.isfinite(lost) else o.evaporated_g
            self.observations[k] = replace(o, water_g=poured - lost, evaporated_g=lost)

    @property
    def water_poured_g(self) -> float:
        """The water added so far (the dish's water plus what evaporated)."""
        return max((o.water_g + o.evaporated_g for o in self.observations), default=0.0)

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

    def _drop_from_dry(self) -> float:
        """Relative drop of the latest turbidity below the look at the dry solute (0 without one).

        A chemist's estimate close to the truth makes the first wet look nearly clear already: measured from it
        alone, the clear plateau after it is less than a quarter lower and the search never ends (the dish fills).
        The dry look is brighter than a milky slurry (by about a quarter for alum), so only a long plateau at least
        ``clear_drop`` below it counts, and only once the readings fell from the first wet look by half of
        ``very_near_drop`` (a milky slurry's plateau does not fall; a clear solution is ~70 % below the dry look)."""
        dry = [o.turbidity for o in self.observations if o.water_g + o.evaporated_g <= 0.0]
        if not dry:
            return 0.0
        return (max(dry) - self.observations[-1].turbidity) / max(abs(max(dry)), 1e-9)

    def _flat_for(self, n: int) -> bool:
        """The last ``n`` changes were all below the threshold, and so was their sum.

        The sum matters for a sparingly soluble solid: a 1 g dose dissolves only a tenth of a gram of
        alum, so a slurry still holding a gram falls a few % a look, within the noise of each pair of
        looks, but not within it over the whole span (alum, seed 0: 95.3, 94.6, 89.7, 89.7 was a
        slurry with 1.1 g undissolved, not a solution).
        """
        obs = self.observations
        if len(obs) < n + 1:
            return False
        pairwise = all(self._unchanged(a, b) for a, b in zip(obs[-n - 1 : -1], obs[-n:]))
        return pairwise and self._unchanged(obs[-n - 1], obs[-1]) and not self._still_falling(obs[-n - 1 :])

    def _still_falling(self, plateau: list[Observation], share: float | None = None) -> bool:
        """The least-squares line through the ``plateau`` looks (turbidity against water) falls at more than
        ``share`` (by default ``plateau_slope_share``) of the mean rate from the most turbid wet look down to it, and by more than its
        own standard error: a slurry still dissolving a little each dose, however small each step's change (alum
        at 25 °C, 4.8 g: 103.7, 104.6, 101.3, 100.8, every pair and the span within their noise, the line 1.5 a
        gram against 2.0 a gram since the peak; 1.6 g undissolved). A clear plateau is flat after a steep fall."""
        wet = [o for o in self.observations if o.water_g > 0.0]
        if not wet:
            return False
        peak = max(wet, key=lambda o: o.turbidity)
        water = np.array([o.water_g for o in plateau])
        level = np.array([o.turbidity for o in plateau])
        run = float(water[0] - peak.water_g)
        dev = water - water.mean()
        if run <= 0.0 or float(dev @ dev) <= 0.0:
            return False
        slope = float(dev @ (level - level.mean()) / (dev @ dev))
        se = float(np.sqrt(np.sum(dev**2 * np.array([o.spread for o in plateau]) ** 2)) / (dev @ dev))
        mean_fall = (peak.turbidity - float(level[0])) / run
        share = self.policy.plateau_slope_share if share is None else share
        return -slope > share * mean_fall and -slope > se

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
            and (
                (drop >= p.clear_drop and not self._still_falling(self.observations[-2:], p.clear_slope_share))
                or (drop >= p.very_near_drop and self._flat_for(p.long_plateau))
                or (  # the first wet look was nearly clear already (an estimate close to the truth)
                    drop >= 0.5 * p.very_near_drop
                    and self._drop_from_dry() >= p.clear_drop
                    and self._flat_for(p.long_plateau)
                )
            )
        ):
            self.dissolved = True
            self.phase = "done"
            self.next_increment_g = 0.0
            return
        water = self.observations[-1].water_g
        if water <= 0.0:
            return  # a look at the dry solute (the turbid reference): the first increment stays as planned
        if self.phase == "coarse" and not self._near(drop):
            grown = self.next_increment_g * (p.growth if len(self.observations) > 1 else 1.0)
            self.next_increment_g = max(min(grown, p.coarse_fraction * water, p.max_increment_g), p.min_increment_g)
        else:
            self.phase = "fine"
            tier = 0 if drop < p.very_near_drop else (1 if drop < p.clear_drop else 2)
            self.next_increment_g = min(max(p.min_increment_g, p.fine_fractions[tier] * water), p.max_increment_g)
        # the solid one step dissolves is below step_solid_g whatever the solubility: it is below solute/water x
        # the step while the solute is undissolved, so the turbidity's fall (over the last few grams) is seen
        bound = p.step_solid_g * water / self.solute_g
        self.next_increment_g = max(min(self.next_increment_g, bound), p.min_increment_g)
        # what the dish will lose to the air over the next round comes on top (a hot dish loses grams a round)
        self.next_increment_g += self.loss_per_round_g()
        self._bound_by_dish(self.water_added_g)

    def loss_per_round_g(self) -> float:
        """The water the dish lost per round over the last three rounds (evaporation; 0 when not measured)."""
        wet = [o for o in self.observations if o.water_g + o.evaporated_g > 0.0]
        if len(wet) < 2:
            return max(wet[-1].evaporated_g, 0.0) if wet else 0.0
        recent = wet[-4:]
        return max((recent[-1].evaporated_g - recent[0].evaporated_g) / (len(recent) - 1), 0.0)

    def _near(self, drop: float) -> bool:
        """The latest turbidity has fallen below the most turbid one: by ``near_drop`` and beyond the two looks'
        scatter (a milky slurry's readings flicker by a percent or two)."""
        if drop < self.policy.near_drop:
            return False
        wet = [o for o in self.observations if o.water_g > 0.0] or self.observations
        peak, last = max(wet, key=lambda o: o.turbidity), self.observations[-1]
        return peak.turbidity - last.turbidity > self.policy.noise_sigmas * math.hypot(peak.spread, last.spread)

    def _bound_by_dish(self, in_dish: float) -> None:
        """No increment past what the dish holds; none left at all: the search ends undissolved (``full``).
        What the dish holds is the water in it now, not all that was poured (a hot dish loses grams a round)."""
        if self.max_water_g is None:
            return
        room = self.max_water_g - in_dish
        if room < self.policy.min_increment_g:
            self.full, self.phase, self.next_increment_g = True, "full", 0.0
        else:
            self.next_increment_g = min(self.next_increment_g, room)

    # -- the answer ---------------------------------------------------------------------
    @property
    def water_added_g(self) -> float:
        """The water in the dish at the latest look."""
        return self.observations[-1].water_g if self.observations else 0.0

    def water_to_dissolve_g(self) -> float:
        """The water that just dissolves the solute: where the turbidity's fall reaches the clear level, within
        the interval between the last turbid and the first clear observation (its midpoint where the fall
        cannot be extrapolated)."""
        if not self.dissolved:
            raise InputError("solubility: the solute has not dissolved yet")
        low, high = self.interval_g()
        end = self._extrapolated_end()
        if end is None:
            return 0.5 * (low + high)
        return min(max(end, low), high)

    def _extrapolated_end(self) -> float | None:
        """Where the solid seen, extrapolated through the last turbid observation and the latest one before it at least
        ``extrapolate_min_g`` less water, reaches zero (None: no such line).

        The undissolved solid falls linearly with the water added. The camera sees it as Beer-Lambert does a
        layer of crystals (opacity 1 - exp(-k m), linear at zero, saturating for a milky slurry), so each reading
        is first turned back into the solid it shows, -ln(1 - excess / contrast), with the clear level from the
        final plateau and the milky end from the most turbid reading; readings near the milky end
        (``linear_below`` of the way up) say too little about the solid and are not used.
        """
        p = self.policy
        clear_at = self._first_clear_index()
        if clear_at < 2:
            return None
        obs = self.observations
        clear_level = float(np.mean([o.turbidity for o in obs[clear_at:]]))
        b = obs[clear_at - 1]
        earlier = [o for o in obs[: clear_at - 1] if o.water_g <= b.water_g - p.extrapolate_min_g]
        if not earlier:
            return None
        a = earlier[-1]
        if a.water_g <= 0 or not a.turbidity > b.turbidity > clear_level:
            return None
        contrast = self._milky_level() - clear_level
        share_a, share_b = (a.turbidity - clear_level) / contrast, (b.turbidity - clear_level) / contrast
        if share_b > p.informative_below:
            return None  # the last turbid look was still milky: the fall was stepped over, nothing to extrapolate
        if share_a <= p.linear_below:
            seen_a, seen_b = -math.log(1.0 - share_a), -math.log(1.0 - share_b)
        else:  # no milky reading to scale by (the first look was already clearing): the readings as they are
            seen_a, seen_b = share_a, share_b
        return b.water_g + seen_b * (b.water_g - a.water_g) / (seen_a - seen_b)

    def _milky_level(self) -> float:
        """The reading of a slurry milky through and through: the most turbid wet reading where another wet one
        agrees with it (a saturated plateau), else the most turbid of all (the dry solute's, a little brighter)."""
        wet = sorted((o for o in self.observations if o.water_g > 0.0), key=lambda o: -o.turbidity)
        if len(wet) >= 2 and self._unchanged(wet[0], wet[1]):
            return wet[0].turbidity
        return max(o.turbidity for o in self.observations)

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
        """The probe's temperature at the end point: the mean of the last turbid and the first clear look."""
        if not self.observations:
            return None
        i = self._first_clear_index() if self.dissolved else len(self.observations) - 1
        temps = [o.temperature_c for o in self.observations[max(i - 1, 0) : i + 1] if o.temperature_c is not None]
        return sum(temps) / len(temps) if temps else None

    def result(self) -> dict:
        """What the run reports: solubility (g per 100 g water) and how it was measured."""
        water = self.water_to_dissolve_g()
        low, high = self.interval_g()
        i = self._first_clear_index()
        evaporated = self.observations[i].evaporated_g
        return {
            "solute": self.solute,
            "solute_g": round(self.solute_g, 4),
            "water_g": round(water, 4),
            "water_interval_g": [round(low, 4), round(high, 4)],
            "solubility_g_per_100g": round(solubility_g_per_100g(self.solute_g, water), 4),
            # the solubility lies between these (the interval's ends): what bounds the answer
            "solubility_interval_g_per_100g": [
                round(solubility_g_per_100g(self.solute_g, high), 4),
                round(solubility_g_per_100g(self.solute_g, low), 4) if low > 0 else None,
            ],
            "end_point": "extrapolated" if self._extrapolated_end() is not None else "midpoint",
            "evaporated_g": round(evaporated, 4),
            "estimate_g_per_100g": self.estimate_g_per_100g,
            "temperature_c": None if self.temperature_c() is None else round(self.temperature_c(), 2),
            "increments": len(self.observations),
        }

    def upper_bound_g_per_100g(self) -> float | None:
        """A dish full and still turbid: the solubility is below solute / (all the water) x 100."""
        return solubility_g_per_100g(self.solute_g, self.water_added_g) if self.full and self.water_added_g else None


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
    close_drop: float = 0.04  # ... or this much clearer than the most turbid observation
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
            clearing = (peak - turbidity) / max(abs(peak), 1e-9) > self.close_drop or self._fell_since_last_water(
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
    solute: str,
    solute_g: float,
    threshold: float = 0.02,
    estimate_g_per_100g: float | None = None,
    max_water_g: float | None = None,
) -> SolubilityProcedure:
    """A blind solubility procedure for ``solute_g`` of ``solute``: started from what it sees, or from the
    chemist's estimate where the experiment gives one (never from a handbook)."""
    return SolubilityProcedure(
        substance(solute).name,
        solute_g,
        IncrementPolicy(threshold=threshold),
        estimate_g_per_100g=estimate_g_per_100g,
        max_water_g=max_water_g,
    )


SECOND_DISH_MIN_SOLUTE_G = 2.0
"""The least solid a second dish weighs: a pour is metered on the dish's 1 g scale, which must see a couple of
digits of it (1.43 g of the mystery solute stopped at a reading of 0, and its run aborted)."""


@dataclass(frozen=True)
class SecondDish:
    """The solute to weigh into a second dish, chosen from what a first (range-finding) dish measured."""

    solute_g: float
    why: str


def second_dish(
    solute_g: float,
    measured_g_per_100g: float | None,
    water_g: float | None,
    upper_bound_g_per_100g: float | None,
    target_water_g: float,
    max_solute_g: float,
    min_solute_g: float = SECOND_DISH_MIN_SOLUTE_G,
    coarse_below: float = 0.6,
) -> SecondDish | None:
    """Range-finding, as a chemist measures a compound nobody has measured: the first dish's mass was a guess.

    The search resolves the end point to about one increment of water (1 g at least, what the dish's
    scale sees), so the answer is as good as the water it needed is large. A first dish that
    dissolved in less than ``coarse_below`` of ``target_water_g`` (a few coarse increments) is
    measured again with the solute that ``target_water_g`` dissolves at its result; a dish that filled
    still turbid (the solubility is below its bound) again with half of what the bound would take, so
    that a solubility well below the bound still dissolves in the dish. None where the first answer stands.
    Only measured figures go in: no handbook.
    """
    if target_water_g <= 0 or max_solute_g <= 0:
        raise InputError("second dish: the target water and the most solute must be positive")

    def weighed(g: float) -> float:
        return round(min(max(g, min_solute_g), max_solute_g), 2)

    if upper_bound_g_per_100g is not None:
        g = weighed(0.5 * upper_bound_g_per_100g * target_water_g / 100.0)
        if g >= solute_g:
            return None  # no less to weigh: the bound is the answer this dish can give
        return SecondDish(g, f"the dish filled: below {upper_bound_g_per_100g:g} g per 100 g; half of what that takes")
    if measured_g_per_100g is None or water_g is None:
        return None
    if water_g >= coarse_below * target_water_g:
        return None
    g = weighed(measured_g_per_100g * target_water_g / 100.0)
    if g <= solute_g * 1.05:
        return None  # the dish holds no more solute than this: the answer stands
    return SecondDish(g, f"dissolved in {water_g:.1f} g of water, coarse; what {target_water_g:g} g dissolves")


def relative_change(history: list[float]) -> float | None:
    """The paper's rule: relative change of the last observation from the one before (None: fewer than two)."""
    if len(history) < 2:
        return None
    return abs(history[-1] - history[-2]) / max(abs(history[-2]), 1e-9)
