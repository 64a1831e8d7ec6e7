"""Weighing a solid by difference: the names of the two readings, and the mass they give.

A chemist does not trust the scale under the dish for a few grams of solid: the stock's
beaker is weighed on the precision balance before the pour and again after it, and what
it lost is what went into the dish (0.01 g, where the hotplate's scale resolves 1 g). The
planner names the two ``weigh`` readings with :func:`solid_weight_key`; the weigh skill
keeps them under ``/procedure/weights``; :func:`solid_by_difference` turns them into the
mass the solubility is computed with.

The water is weighed the same way: the water beaker stands on the balance between pours,
and :func:`water_by_difference` turns a reading into the water added, cross-checked
against the pours' own (coarser) readings; :func:`solute_mass` says which measurement of
the solute's mass to trust, most precise first. Both are pure (readings in, decisions
out): the observe_turbidity skill reads the devices and feeds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from chembt.chemistry import substance
from chembt.errors import InputError

PREFIX = "solid:"
WATER_AGREEMENT_G = 3.0  # the balance's difference and the pours' 1 g readings agree within this (a few digits) ...
WATER_AGREEMENT_SHARE = 0.25  # ... or this share of what was poured (a small spill, a drop on the lip)
# the stock's loss on the balance and the pours' 1 g readings agree within two digits (a settled reading is within
# half a digit; grains in flight when the pour stopped; 78 runs: -0.73..+0.79 g) ...
SOLID_AGREEMENT_G = 2.0
SOLID_AGREEMENT_SHARE = 0.05  # ... or this share of the loss; a larger gap is solid that missed the dish
BY_DIFFERENCE = "balance, by difference (0.01 g)"
POURED_G = 0.05  # more water than this between two looks: a pour went in
IDLE_LOSS_MAX_G = 0.5  # the water beaker idle between two readings loses less (~0.8 g/h at room temperature)
WHEN = ("before", "after")


def solid_weight_key(reagent: str, when: str) -> str:
    """The blackboard name of the stock's weight ``when`` ("before"/"after") its pour."""
    if when not in WHEN:
        raise ValueError(f"when: one of {WHEN}, got {when!r}")
    return f"{PREFIX}{reagent}:{when}"


@dataclass(frozen=True)
class WeighedSolid:
    reagent: str  # the name it was poured under (the XDL's)
    before_g: float
    after_g: float

    @property
    def mass_g(self) -> float:
        return round(self.before_g - self.after_g, 6)


def solid_by_difference(weights: dict) -> dict[str, WeighedSolid]:
    """Every solid weighed before and after its pour, by reagent name (incomplete pairs left out)."""
    found: dict[str, dict[str, float]] = {}
    for key, value in (weights or {}).items():
        if not isinstance(key, str) or not key.startswith(PREFIX):
            continue
        reagent, _, when = key[len(PREFIX) :].rpartition(":")
        if reagent and when in WHEN and isinstance(value, (int, float)):
            found.setdefault(reagent, {})[when] = float(value)
    return {r: WeighedSolid(r, w["before"], w["after"]) for r, w in found.items() if len(w) == 2}


@dataclass(frozen=True)
class WaterWeighing:
    """The water added so far, from one reading of the balance under the water beaker."""

    water_g: float
    start_g: float  # the beaker's weight before the first pour
    start_reconstructed: bool = False  # nobody weighed it before the first pour: from that pour's reading
    by_difference_g: float | None = None
    disagreement: str | None = None  # set when the balance no longer sees the beaker: the pours' readings are used


@dataclass(frozen=True)
class BeakerReading:
    """One stable reading of the balance under the water beaker: when, what it read, what the pours into the dish had
    read by then and when the last pour ended (None: none yet)."""

    time_s: float
    reading_g: float
    poured_g: float
    pour_done_s: float | None = None


@dataclass
class BeakerLedger:
    """The water beaker's readings over a search, to tell the water it poured from the water it lost to the air.

    The beaker stands open on the balance for the whole search (a 70 °C search: 1.5 h, 1.2-1.45 g evaporated at room
    temperature), and its loss since the start counted that as poured water. It is read at the start of each look
    (just after the pour before it) and at its end (just before the next pour): a pair of readings with no pour between
    them is the beaker's own loss, idle; their pooled rate, times the time between the readings around each pour, is
    what it lost to the air while pouring. The water poured is what it lost across the pours less that."""

    readings: list[BeakerReading] = field(default_factory=list)

    def add(self, reading: BeakerReading) -> None:
        self.readings.append(reading)

    def _intervals(self) -> list[tuple[bool, float, float]]:
        """(a pour between them, the beaker's loss, seconds) for each pair of successive readings."""
        out = []
        for a, b in zip(self.readings, self.readings[1:]):
            poured = b.poured_g != a.poured_g or (b.pour_done_s is not None and b.pour_done_s > a.time_s)
            lost = a.reading_g - b.reading_g
            # an "idle" loss beyond what open water evaporates is something else (a pour the dish's scale missed, the
            # beaker lifted): no measure of evaporation, counted as poured
            out.append((poured or abs(lost) > IDLE_LOSS_MAX_G, lost, max(b.time_s - a.time_s, 0.0)))
        return out

    @property
    def idle_rate_g_per_s(self) -> float:
        """The beaker's own loss rate, pooled over the idle pairs (0 before there is one; never negative)."""
        idle = [(lost, dt) for poured, lost, dt in self._intervals() if not poured]
        time = sum(dt for _, dt in idle)
        return max(sum(lost for lost, _ in idle) / time, 0.0) if time > 0 else 0.0

    def own_loss_g(self) -> float:
        """What the beaker lost to the air since its first reading: idle pairs as read, around each pour the idle
        rate known by then times its time. A later idle pair never revises what an earlier pour was charged: a rate
        that grew with more looks would take water back from pours already counted, and the count must not step
        back (the search stops on that)."""
        lost_idle = time_idle = charged = 0.0
        for poured, lost, dt in self._intervals():
            if poured:
                charged += dt * max(lost_idle / time_idle, 0.0) if time_idle > 0 else 0.0
            else:
                charged += lost
                lost_idle += lost
                time_idle += dt
        return charged


def water_by_difference(
    start_g: float | None,
    reading_g: float,
    poured_g: float | None,
    balance: str = "the balance",
    since: tuple[float, float] | None = None,
    own_loss_g: float = 0.0,
) -> WaterWeighing:
    """Water added = what the water beaker lost on the balance, unless the pours' readings disagree.

    ``poured_g`` is what the pours of water read in all (None: no pour left its reading); ``since``
    is (water, pours' readings) at the last look where the two agreed (default: none yet, (0, 0)).
    The two are compared over the pours since then, not in all: a pour's reading on the dish's scale
    misses what the hot dish evaporated while it poured (about 1 g a pour at 70 °C), which adds up
    over a search to more than any fixed share, while the beaker leaving the balance (the plan set it
    down elsewhere to free it) changes one look's difference by the beaker's whole weight. When they
    differ by more than a few digits (or a quarter of what was poured since), the pours' readings
    carry the water on from the last agreeing look, so the count never steps back. ``own_loss_g``: what the
    beaker itself lost to the air since the start (:meth:`BeakerLedger.own_loss_g`), not poured.
    """
    poured = poured_g or 0.0
    agreed_water, agreed_poured = since if since is not None else (0.0, 0.0)
    reconstructed = start_g is None
    start = reading_g + poured if reconstructed else float(start_g)
    by_difference = max(start - reading_g - (0.0 if reconstructed else own_loss_g), 0.0)
    lost, read = by_difference - agreed_water, poured - agreed_poured
    if poured_g is not None and abs(lost - read) > max(WATER_AGREEMENT_G, WATER_AGREEMENT_SHARE * read):
        why = (
            f"the balance's difference ({lost:.2f} g since the last agreeing look) disagrees with the pours' "
            f"readings ({read:.2f} g): the water beaker is not on {balance}"
        )
        return WaterWeighing(agreed_water + read, start, reconstructed, by_difference, why)
    return WaterWeighing(by_difference, start, reconstructed, by_difference)


def poured_into(pour_totals: dict, vessel: str) -> dict[str, float]:
    """What the pours into ``vessel`` read, by reagent (``/pours/total`` is keyed (target, reagent))."""
    found: dict[str, float] = {}
    for (target, reagent), grams in (pour_totals or {}).items():
        if target == vessel:
            found[reagent] = found.get(reagent, 0.0) + float(grams)
    return found


@dataclass(frozen=True)
class SoluteMass:
    name: str  # the substance's name (chembt.chemistry)
    mass_g: float
    source: dict = field(default_factory=dict)  # "solute_source" and what it was measured from


def solute_mass(
    vessel: str,
    solute: str | None,
    solute_g: float | None,
    weights: dict,
    poured: dict[str, float],
    layout_solids: dict[str, float],
) -> SoluteMass:
    """The solute in ``vessel`` and its mass, most precise first: the ``solute_g`` given, the stock
    weighed by difference on the balance (0.01 g), the pours' own readings (the scale under the dish,
    1 g), the lab layout. ``poured`` is :func:`poured_into`'s answer; names may be the XDL's
    ("potassium alum") or the substance's ("alum"). Raises InputError when neither is known, and when the
    stock lost more than the scale under the dish saw arrive (a solid pour that spilled: the stock's loss
    is then no measure of what dissolves; a run had reported 242 g per 100 g, 97.5 % off, from one)."""
    solids = {r: g for r, g in poured.items() if r != "water"}
    name = solute
    if name is None and solids:
        name = max(solids, key=solids.get)
    if name is None and layout_solids:
        name = max(layout_solids, key=layout_solids.get)
    if name is None:
        raise InputError(f"which solute is in {vessel}? (none poured, none in the layout: give solute)")
    name = substance(name).name
    by_name = {substance(r).name: g for r, g in solids.items()}.get(name)
    weighed = {substance(r).name: w for r, w in solid_by_difference(weights).items()}.get(name)
    if solute_g is not None:
        return SoluteMass(name, float(solute_g), {"solute_source": "solute_g argument"})
    if weighed is not None and weighed.mass_g > 0:
        if by_name is not None and weighed.mass_g - by_name > max(
            SOLID_AGREEMENT_G, SOLID_AGREEMENT_SHARE * weighed.mass_g
        ):
            # what left the stock is not what the dish holds: the difference is no measure of the solute
            raise InputError(
                f"{name}: {weighed.mass_g:.2f} g left the stock (balance, by difference) but the scale under "
                f"{vessel} read {by_name:.2f} g poured in: {weighed.mass_g - by_name:.1f} g missed {vessel} (spilled?)"
            )
        return SoluteMass(
            name,
            weighed.mass_g,
            {
                "solute_source": BY_DIFFERENCE,
                "solute_before_g": weighed.before_g,
                "solute_after_g": weighed.after_g,
                "solute_pour_reading_g": None if by_name is None else round(by_name, 3),
            },
        )
    if by_name:
        return SoluteMass(name, float(by_name), {"solute_source": "pour reading (the scale under the dish)"})
    layout = {substance(k).name: v for k, v in (layout_solids or {}).items()}.get(name)
    if layout:
        return SoluteMass(name, float(layout), {"solute_source": "lab layout"})
    raise InputError(f"how much {name} is in {vessel}? (give solute_g)")


@dataclass(frozen=True)
class DishLook:
    """One reading of the dish's own scale: when, the water the balance says was added by then, what it read."""

    time_s: float
    poured_g: float  # the water added so far (balance, by difference)
    reading_g: float | None  # the dish's scale (the mean of a stirred read), None: not read at this look
    zero: int  # which zero of the dish's scale it reads against (0: the search's own)
    look_s: float | None = None  # when the turbidity the look counts was seen (default: time_s)

    @property
    def seen_s(self) -> float:
        return self.time_s if self.look_s is None else self.look_s


@dataclass
class DishLoss:
    """The water the dish did not keep (evaporation from the open dish, a drip that missed it), from the dish's own
    scale, fitted over every look of the search.

    The dish's scale keeps ONE zero for the whole search (the plan tares it once, before the solute; a pour weighs
    by the change of the reading from its start), so each look's reading is the dish's contents less a constant:
    ``poured - reading = c + rate x (time the dish has held water)``. Least squares over all looks gives the rate
    with an error that shrinks with the number of looks (one reading's noise each, not a sum of zeroings); the
    water lost by a look is ``rate x its time wet``, never negative. A re-zero during the search (a plan that tares
    before each pour) starts a new constant, with the tare itself a reading of 0 at the water poured by then: that
    is the old round-by-round difference, whose error adds up over the rounds (the fit still weighs it right).
    """

    looks: list[DishLook] = field(default_factory=list)
    zeros: list[tuple[float, float, int]] = field(default_factory=list)  # re-zeros: (time s, water poured g, zero)
    wet_since_s: float | None = None  # when water first went into the dish
    rate_g_per_s: float = 0.0
    rate_se_g_per_s: float | None = None  # None: not yet measurable (fewer looks than the fit's unknowns)
    zeroed_at_s: float | None = None  # the dish scale's latest zero seen

    def add(
        self,
        time_s: float,
        poured_total_g: float,
        dish_reading_g: float | None,
        zeroed_at_s: float | None = None,
        wet_since_s: float | None = None,
        look_s: float | None = None,
    ) -> float:
        """One look at ``time_s``: the water added so far, the dish's scale now (None: not read), when the scale was
        last zeroed (None: unknown, taken as the search's one zero) and when the first water went in (None: between
        the last dry look and this one); ``look_s``: when the dish was seen as the look counts it (the camera's frames,
        before the dish was weighed; default ``time_s``). Returns the water lost by then (g)."""
        t, poured = float(time_s), float(poured_total_g)
        zero = self.looks[-1].zero if self.looks else 0
        if zeroed_at_s is not None:
            zeroed = float(zeroed_at_s)
            seen = self.zeroed_at_s if self.zeroed_at_s is not None else (self.looks[0].time_s if self.looks else None)
            if seen is not None and zeroed > seen:  # zeroed since the last look (the first, when none was seen)
                zero += 1  # re-zeroed since the last look: a reading of 0 then, with the water poured by then
                self.zeros.append((zeroed, self.looks[-1].poured_g, zero))
            self.zeroed_at_s = zeroed if self.zeroed_at_s is None else max(self.zeroed_at_s, zeroed)
        if self.wet_since_s is None and poured > POURED_G:
            dry = [look.time_s for look in self.looks]
            if wet_since_s is not None and (not dry or float(wet_since_s) >= dry[-1]):
                self.wet_since_s = min(float(wet_since_s), t)
            else:
                self.wet_since_s = 0.5 * (dry[-1] + t) if dry else t
        reading = None if dish_reading_g is None or not math.isfinite(dish_reading_g) else float(dish_reading_g)
        self.looks.append(DishLook(t, poured, reading, zero, None if look_s is None else float(look_s)))
        self._fit()
        return self.loss_at(self.looks[-1].seen_s)

    def wet_s(self, time_s: float) -> float:
        """How long the dish had held water at ``time_s``."""
        return 0.0 if self.wet_since_s is None else max(float(time_s) - self.wet_since_s, 0.0)

    def loss_at(self, time_s: float) -> float:
        """The water lost by ``time_s`` (g), never negative."""
        return max(self.rate_g_per_s, 0.0) * self.wet_s(time_s)

    def loss_se_at(self, time_s: float) -> float | None:
        """The standard error of :meth:`loss_at` (None while the rate is not measurable)."""
        return None if self.rate_se_g_per_s is None else self.rate_se_g_per_s * self.wet_s(time_s)

    def losses(self) -> list[float]:
        """The water lost by each look so far, as the fit over all of them says now."""
        return [self.loss_at(look.seen_s) for look in self.looks]

    @property
    def loss_g(self) -> float:
        """The water lost by the latest look."""
        return self.loss_at(self.looks[-1].seen_s) if self.looks else 0.0

    def _fit(self) -> None:
        """Least squares of (poured - reading) = c[zero] + rate x time wet over the looks read and the re-zeros;
        a negative rate (no dish gains water of itself) is taken as 0."""
        points = [
            (look.poured_g - look.reading_g, self.wet_s(look.time_s), look.zero)
            for look in self.looks
            if look.reading_g is not None
        ]
        points += [(poured, self.wet_s(t), zero) for t, poured, zero in self.zeros]
        zeros = sorted({zero for _, _, zero in points})
        spread = {z: {round(x, 6) for _, x, zz in points if zz == z} for z in zeros}
        if not any(len(xs) > 1 for xs in spread.values()):  # no zero read at two times wet: no rate to see
            self.rate_g_per_s, self.rate_se_g_per_s = 0.0, None
            return
        y = np.array([d for d, _, _ in points])
        X = np.zeros((len(points), len(zeros) + 1))
        for row, (_, x, zero) in enumerate(points):
            X[row, zeros.index(zero)] = 1.0
            X[row, -1] = x
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        dof = len(points) - np.linalg.matrix_rank(X)
        rate = float(coef[-1])
        se = None
        if dof > 0:
            residual = y - X @ coef
            sigma2 = float(residual @ residual) / dof
            cov = sigma2 * np.linalg.pinv(X.T @ X)
            se = math.sqrt(max(float(cov[-1, -1]), 0.0))
        self.rate_g_per_s, self.rate_se_g_per_s = max(rate, 0.0), se
