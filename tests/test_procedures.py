"""The solubility increment policy and result, and the recrystallisation report, on model observations.

The turbidity model here is this test's own: the camera looks down a column of crystals
(Beer-Lambert: opacity 1 - exp(-k m) of the solid m it sees, linear at zero, a milky slurry
saturating it), a few milligrams under a detection floor are not seen, part of the solid has
settled by the time of the look, and the sample's true solubility is off the handbook's.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from chembt.errors import InputError
from chembt.procedures import (
    DishLoss,
    IncrementPolicy,
    RecrystallisationMonitor,
    SolubilityProcedure,
    error_pct,
    poured_into,
    relative_change,
    solubility_g_per_100g,
    solute_mass,
    start_solubility,
    water_by_difference,
)
from chembt.procedures.weighing import solid_weight_key


def opacity(solid_g, k=1.0, seen=0.7, floor_g=0.003):
    return 1.0 - math.exp(-k * max(seen * solid_g - floor_g, 0.0))


def turbidity(solute_g, water_g, solubility, rng=None, k=1.0, floor_g=0.003):
    undissolved = max(solute_g - solubility * water_g / 100.0, 0.0)
    value = 60.0 + 170.0 * opacity(undissolved, k, floor_g=floor_g)
    return value + (rng.normal(0, 0.3) if rng is not None else 0.0)


def run_procedure(solute_g, solubility, rng, pour_sd=0.1, policy=None, estimate=None):
    proc = SolubilityProcedure("x", solute_g, policy or IncrementPolicy(), estimate_g_per_100g=estimate)
    water = 0.0
    for _ in range(80):
        water += max(proc.next_increment_g + rng.normal(0, pour_sd), 0.05)  # the pour is not exact; the balance is
        if proc.observe(round(water, 2), turbidity(solute_g, water, solubility, rng), 21.0):
            return proc
    raise AssertionError("never dissolved")


@pytest.mark.parametrize(
    "solute_g, handbook, estimate",
    [(12.0, 35.9, None), (40.0, 203.9, None), (4.0, 11.6, None), (12.0, 35.9, 35.9), (4.0, 11.6, 12.5)],
)
def test_blind_increments_measure_a_sample_off_the_handbook(solute_g, handbook, estimate):
    """Each sample's truth is off the handbook by up to 15 % and the camera misses a few mg: blind, or with an
    estimate (the handbook's, or one 8 % off), the answer is measured: 1 % mean, 2 % at worst."""
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(8):
        truth = handbook * rng.uniform(0.85, 1.15)
        proc = run_procedure(solute_g, truth, rng, estimate=estimate)
        result = proc.result()
        errors.append(error_pct(result["solubility_g_per_100g"], truth))
        low, high = result["water_interval_g"]
        true_water = 100.0 * solute_g / truth
        assert low - 0.011 <= true_water <= high + 0.2  # the balance reads to 0.01 g; the floor and the clear band
        assert result["temperature_c"] == pytest.approx(21.0)
    assert np.mean(errors) <= 1.0 and max(errors) <= 2.0, errors


def test_fixed_ten_gram_increments_are_what_the_adaptive_policy_beats():
    rng = np.random.default_rng(1)
    paper = IncrementPolicy(first_fraction=10.0, first_max_g=10.0, growth=1.0, near_drop=2.0, min_increment_g=10.0)
    fixed = run_procedure(5.0, 35.9, rng, policy=paper)
    adaptive = run_procedure(5.0, 35.9, rng)
    assert error_pct(adaptive.result()["solubility_g_per_100g"], 35.9) < error_pct(
        fixed.result()["solubility_g_per_100g"], 35.9
    )
    assert fixed.observations[1].water_g - fixed.observations[0].water_g == pytest.approx(10.0, abs=0.5)


def test_increments_shrink_once_the_turbidity_falls():
    proc = SolubilityProcedure("nacl", 10.0)
    assert proc.next_increment_g == pytest.approx(10.0 / 3.0)  # the water 300 g/100 g would need
    assert SolubilityProcedure("nacl", 10.0, estimate_g_per_100g=36.0).next_increment_g == pytest.approx(
        0.8 * 1000 / 36.0
    )
    proc.observe(3.0, 230.0)
    assert proc.next_increment_g == pytest.approx(1.0)  # milky: 8 % of the water so far, at least the least dose
    proc.observe(20.0, 229.5)
    assert proc.next_increment_g == pytest.approx(1.5)  # still saturated: grow (1.5x), by 8 % of the water at most
    proc.observe(30.0, 229.8)
    assert proc.next_increment_g == pytest.approx(2.25)
    proc.observe(33.0, 200.0)  # a clear drop: close to dissolving
    assert proc.phase == "fine"
    assert proc.next_increment_g == pytest.approx(0.06 * 33.0)
    proc.observe(34.5, 110.0)  # half-way to clear: finer
    assert proc.next_increment_g == pytest.approx(max(1.0, 0.02 * 34.5))


def test_a_slurry_that_falls_slowly_within_each_pairs_noise_is_not_a_plateau():
    """Sparingly soluble alum: each 1 g dose dissolves a tenth of a gram, so a slurry with a gram left falls a few %
    a look, each pair of noisy looks within tolerance; over the span the fall is beyond it, and the search goes on
    (the readings of alum, seed 0, whose search stopped here with 1.1 g undissolved)."""
    proc = SolubilityProcedure("alum", 4.0)
    for water, reading in ((4.0, 126.4), (10.0, 110.0), (14.0, 100.0), (18.0, 95.3), (19.0, 94.6), (20.0, 92.1)):
        assert not proc.observe(water, reading, spread=1.5), (water, reading)
    assert not proc.observe(21.0, 89.7, spread=1.5)  # 29 % below the peak, each step within 5.6 %, 5.9 % in all
    assert not proc.dissolved
    for water in (22.0, 23.0, 24.0, 25.0):  # now the readings stand: a plateau of the solution
        proc.observe(water, 60.0, spread=1.5)
    assert proc.dissolved


def test_a_flat_milky_slurry_is_not_dissolved():
    proc = SolubilityProcedure("nacl", 10.0)
    assert not proc.observe(3.0, 230.0)
    assert not proc.observe(5.0, 229.8)  # changed by 0.1 %, but nowhere near clear
    assert not proc.dissolved


def test_a_solution_that_was_never_milky_ends_on_a_long_plateau():
    proc = SolubilityProcedure("nacl", 0.3)
    for water, value in [(1.0, 86.0), (2.0, 55.7), (3.0, 55.2), (4.0, 55.4)]:
        done = proc.observe(water, value)
    assert not done  # two flat changes so far
    assert proc.observe(5.0, 55.1)
    assert proc.interval_g() == (1.0, 2.0)


def test_the_clear_plateau_starts_where_the_readings_reach_the_clear_level():
    proc = SolubilityProcedure("nacl", 6.21)
    for water, value in [
        (14.27, 107.7),
        (15.01, 105.7),
        (15.80, 98.7),
        (16.62, 87.3),
        (17.47, 50.5),
        (18.34, 51.6),
        (19.23, 51.9),
    ]:
        proc.observe(water, value)
    assert proc.dissolved
    assert proc.interval_g() == (16.62, 17.47)  # 50.5 -> 51.6 is 2.2 %, noise of a clear dish, not dissolving


def test_result_arithmetic_and_bad_input():
    assert solubility_g_per_100g(5.0, 13.9) == pytest.approx(35.97, abs=0.01)
    assert error_pct(33.2, 35.8) == pytest.approx(7.26, abs=0.01)
    with pytest.raises(InputError, match="positive"):
        SolubilityProcedure("nacl", 0.0)
    proc = SolubilityProcedure("nacl", 5.0)
    with pytest.raises(InputError, match="not dissolved"):
        proc.result()
    proc.observe(4.0, 230.0)
    with pytest.raises(InputError, match="went down"):
        proc.observe(3.0, 229.0)
    with pytest.raises(InputError, match="no water"):
        solubility_g_per_100g(5.0, 0.0)


def test_recrystallisation_report_sees_dissolving_hot_and_crystals_cooling():
    m = RecrystallisationMonitor()
    for t, (phase, value, temp) in enumerate(
        [
            ("heating", 225, 30),
            ("hot", 150, 55),
            ("hot", 70, 60),
            ("hot", 69.5, 60),
            ("cooling", 70, 45),
            ("cooling", 95, 30),
            ("cooling", 140, 22),
        ]
    ):
        m.observe(phase, value, temp, float(t))
    report = m.report()
    assert report["dissolved_hot"] and report["crystals_observed"]
    assert report["crystals_at_c"] == 30
    assert report["turbidity_rise_pct"] == pytest.approx(100 * (140 - 69.5) / 69.5)
    never = RecrystallisationMonitor()
    never.observe("hot", 225, 60, 0.0)
    never.observe("hot", 224, 60, 1.0)  # flat but milky: not dissolved
    assert not never.report()["dissolved_hot"]
    with pytest.raises(InputError, match="phase"):
        never.observe("boiling", 100, 100, 2.0)


def test_a_dish_clouding_while_it_stands_hot_was_not_judged_dissolved_by_its_later_rise():
    """The first hot looks are steady; the open dish then loses its water and clouds. Nothing fell: not dissolved."""
    drying = RecrystallisationMonitor()
    for t, value in enumerate([57.8, 58.4, 60.4, 67.8, 79.9, 90.5]):
        drying.observe("hot", value, 58.0, float(t))
        assert not drying.satisfies("dissolved"), f"look {t}"
    # the same looks after a turbid reference before heating: the first steady pair is the clear level
    referenced = RecrystallisationMonitor()
    referenced.observe("heating", 141.0, 35.0, 0.0)
    for t, value in enumerate([57.8, 58.4, 60.4], start=1):
        referenced.observe("hot", value, 58.0, float(t))
    assert referenced.clear_level() == 58.4


def test_a_milky_slurry_drifting_a_few_percent_lower_is_not_dissolved():
    """Alum dissolves slowly: its slurry drifts from 157 to 140 and stays flat there, far above the clear level (~60)."""
    proc = SolubilityProcedure("alum", 8.0, estimate_g_per_100g=12.7)
    readings = [
        (0.0, 156.6),
        (1.9, 154.3),
        (3.9, 151.5),
        (5.9, 151.5),
        (7.9, 152.7),
        (9.8, 148.8),
        (12.0, 154.0),
        (14.1, 152.2),
        (16.1, 145.9),
        (18.3, 144.4),
        (20.4, 146.3),
        (22.5, 140.3),
        (24.6, 140.8),
        (26.8, 141.4),
        (28.9, 139.9),
    ]
    assert not any(proc.observe(water, value, 22.0) for water, value in readings)


# -- stirring on near saturation ---------------------------------------------------------------
from chembt.procedures.solubility import StirOn  # noqa: E402


class SlowSlurry:
    """This test's own dissolution model: dm/dt = -k m^(2/3) (m - m_excess) / m_sat (the last solid dissolves
    ever more slowly near saturation), turbidity as in ``turbidity`` above, with a flickering light."""

    def __init__(self, solute_g, solubility, rng, k=0.3, flicker=0.02):
        self.solute_g, self.solubility, self.rng, self.k, self.flicker = solute_g, solubility, rng, k, flicker
        self.solid, self.water = solute_g, 0.0

    def add_water(self, g):
        self.water += g

    def stir(self, seconds, dt=0.5):
        m_sat = self.solubility * self.water / 100.0
        for _ in range(int(seconds / dt)):
            excess = self.solute_g - m_sat
            self.solid = max(
                self.solid - self.k * self.solid ** (2 / 3) * (self.solid - excess) / m_sat * dt, max(excess, 0.0)
            )

    def look(self, frames=5):
        values = (60.0 + 170.0 * opacity(self.solid)) * (1.0 + self.rng.normal(0, self.flicker, frames))
        return float(np.mean(values)), float(np.std(values, ddof=1) / math.sqrt(frames))


def measure_slowly(solute_g, solubility, seed, stir_on: bool):
    rng = np.random.default_rng(seed)
    dish = SlowSlurry(solute_g, solubility, rng)
    proc = SolubilityProcedure("x", solute_g, estimate_g_per_100g=solubility * 0.97)
    t = 0.0
    for _ in range(40):
        dish.add_water(max(proc.next_increment_g + rng.normal(0, 0.1), 0.3))
        dish.stir(120.0)
        t += 160.0
        rule = StirOn(proc)
        while True:
            value, spread = dish.look()
            extra = rule.more_stirring(value, t, spread) if stir_on else 0.0
            if not extra:
                break
            dish.stir(extra)
            t += extra + 5.0
        if proc.observe(round(dish.water, 2), value, 21.0, spread):
            return proc
    raise AssertionError("never dissolved")


def test_stirring_on_while_the_turbidity_falls_removes_the_slow_solutes_low_bias():
    """A slowly dissolving solute still shows its last solid after a fixed stir: without stirring on, more water is
    counted than dissolves it (low); stirring on while the liquid still clears measures it."""
    errors = {True: [], False: []}
    for seed in range(6):
        for stir_on in (True, False):
            result = measure_slowly(40.0, 204.0, seed, stir_on).result()
            errors[stir_on].append(100.0 * (result["solubility_g_per_100g"] / 204.0 - 1.0))
    assert np.mean(errors[False]) < -3.0, errors  # the bias this rule is for
    assert np.mean(np.abs(errors[True])) <= 2.0, errors


def test_stir_on_rule_stirs_while_clearing_and_stops_on_a_plateau_or_at_its_limit():
    proc = SolubilityProcedure("x", 10.0)
    assert StirOn(proc).more_stirring(200.0, 0.0) == 0.0  # nothing observed yet: nothing to compare with
    proc.observe(20.0, 230.0)
    assert StirOn(proc).more_stirring(229.0, 0.0) == 0.0  # still as milky as ever: it needs water, not time
    rule = StirOn(proc, step_s=60.0, max_total_s=150.0)
    assert rule.more_stirring(200.0, 0.0, 0.5) == 60.0  # has begun to clear
    assert rule.more_stirring(180.0, 65.0, 0.5) == 60.0  # 10 % a minute: stir on
    assert rule.more_stirring(160.0, 130.0, 0.5) == pytest.approx(30.0)  # only what is left of the limit
    assert rule.more_stirring(140.0, 165.0, 0.5) == 0.0  # the limit
    flat = StirOn(proc)
    flat.more_stirring(150.0, 0.0, 0.5)
    assert flat.more_stirring(149.5, 65.0, 0.5) == 0.0  # a slurry at equilibrium below saturation
    noisy = StirOn(proc)
    noisy.more_stirring(150.0, 0.0, 2.0)
    assert noisy.more_stirring(146.0, 65.0, 2.0) == 0.0  # a fall within the looks' own scatter


def test_a_first_look_clearer_than_the_last_water_stirs_on():
    """Sucrose seed 0: 5 % more water than it needed read 144.2 after one stir against 147.0 before (2 % below it,
    less than the "close" drop from the most turbid 148.4), and counted as turbid: the answer came out 9 % low."""
    proc = SolubilityProcedure("sucrose", 40.4, estimate_g_per_100g=207.0)
    for water, value in [(0.0, 150.3), (16.16, 148.35), (18.31, 147.04)]:
        proc.observe(water, value, 22.0, spread=0.3)
    assert StirOn(proc).more_stirring(144.2, 0.0, 0.3) == 60.0
    assert StirOn(proc).more_stirring(146.4, 0.0, 0.3) == 0.0  # a slurry short of water: a little dissolved, flat
    assert StirOn(proc).more_stirring(144.2, 0.0, 1.5) == 0.0  # a fall within the looks' scatter
    dry = SolubilityProcedure("sucrose", 40.4, estimate_g_per_100g=207.0)
    dry.observe(0.0, 150.3, 22.0, spread=0.3)
    assert StirOn(dry).more_stirring(146.0, 0.0, 0.3) == 0.0  # the first water against the dry solute: another state


def test_flickering_clear_readings_are_a_plateau_within_their_standard_error():
    readings = [(17.0, 150.0), (18.0, 120.0), (19.0, 58.0), (20.0, 55.5), (21.0, 57.8)]  # +-2.5 % per look
    noisy = SolubilityProcedure("nacl", 6.8)
    assert not any(noisy.observe(w, v, spread=0.0) for w, v in readings)
    known = SolubilityProcedure("nacl", 6.8)
    done = [known.observe(w, v, spread=1.2) for w, v in readings]
    assert done[-2] or done[-1]
    assert known.interval_g() == (18.0, 19.0)


def test_a_reading_a_twentieth_of_the_way_to_milky_is_solid_still_there():
    """56.1 against a clear 52.8, a twentieth of the way to milky: with a camera linear at zero (Beer-Lambert)
    that is tens of mg of solid, not noise, so it is the last turbid look (the old square-root optics made 2 mg
    read so, and it was counted clear). Readings within 2 % of the contrast still count as the clear level."""
    proc = SolubilityProcedure("sucrose", 38.49, estimate_g_per_100g=206.0)
    for water, value in [(15.31, 121.6), (16.51, 122.2), (17.68, 121.0), (18.82, 56.1), (19.95, 51.7), (21.06, 52.8)]:
        proc.observe(water, value, 21.5, spread=0.4)
    assert proc.dissolved
    assert proc.interval_g() == (18.82, 19.95)
    near = SolubilityProcedure("sucrose", 38.49, estimate_g_per_100g=206.0)
    for water, value in [(15.31, 121.6), (16.51, 122.2), (17.68, 121.0), (18.82, 53.9), (19.95, 51.7), (21.06, 52.8)]:
        near.observe(water, value, 21.5, spread=0.4)
    assert near.interval_g() == (17.68, 18.82)
    short = SolubilityProcedure("sucrose", 38.49, estimate_g_per_100g=206.0)  # a slurry short of water stays milky
    for water, value in [(15.31, 121.6), (16.51, 122.2), (17.68, 121.0), (18.82, 70.0), (19.95, 51.7), (21.06, 52.8)]:
        short.observe(water, value, 21.5, spread=0.4)
    assert short.interval_g() == (18.82, 19.95)


def test_an_observation_still_clearing_at_the_stirring_limit_counts_as_clear():
    proc = SolubilityProcedure("nacl", 6.5, estimate_g_per_100g=36.0)
    for water, value, clearing in [
        (14.1, 115.0, False),
        (16.3, 103.0, False),
        (18.5, 80.0, True),
        (20.8, 55.3, False),
        (23.0, 55.0, False),
    ]:
        proc.observe(water, value, 21.0, spread=0.4, clearing=clearing)
    assert proc.dissolved
    assert proc.interval_g() == (16.3, 18.5)
    rule = StirOn(proc, step_s=60.0, max_total_s=60.0)
    rule.more_stirring(100.0, 0.0, 0.3)
    assert rule.more_stirring(90.0, 65.0, 0.3) == 0.0 and rule.cut_short  # at its limit, still falling


def test_a_look_at_the_dry_solute_keeps_the_priors_first_increment():
    """The run looks at the dish before any water (the turbid reference): that must not reset the plan to the
    smallest step (a whole run then crept up in 1 g steps from zero, ten rounds instead of three)."""
    proc = SolubilityProcedure("nacl", 10.0, IncrementPolicy(), estimate_g_per_100g=36.0)
    planned = proc.next_increment_g
    assert planned == pytest.approx(0.8 * 100.0 * 10.0 / 36.0)
    assert not proc.observe(0.0, 229.0, 21.0)
    assert proc.next_increment_g == pytest.approx(planned)
    assert not proc.observe(planned, 228.0, 21.0)
    assert proc.next_increment_g < planned  # then the fine steps


def test_a_bright_dry_reference_does_not_make_a_milky_plateau_look_clear():
    """The dry solute looked at 130, the wet slurry stays milky near 90: three flat slurry readings are not a
    solution (measured from the dry look they were 30 % "clearer", and a long plateau ended the run 17 % high)."""
    proc = SolubilityProcedure("alum", 4.3, IncrementPolicy(), estimate_g_per_100g=12.3)
    assert not proc.observe(0.0, 130.0, 21.0)
    for water, turbidity in ((27.9, 99.7), (29.2, 90.7), (30.5, 90.9), (31.8, 90.5), (33.1, 90.8)):
        assert not proc.observe(water, turbidity, 21.0), (water, turbidity)
    assert proc.peak_turbidity == 99.7


# -- weighing by difference, the handbook prior, the paper's rule (chembt.procedures, no robot) --------------


def test_water_is_what_the_beaker_lost_while_the_pours_agree():
    weighing = water_by_difference(300.0, 284.37, 16.0, "balance")
    assert weighing.water_g == pytest.approx(15.63) and weighing.disagreement is None
    assert not weighing.start_reconstructed


def test_water_falls_back_to_the_pours_when_the_balance_no_longer_sees_the_beaker():
    weighing = water_by_difference(0.0, 0.0, 23.0, "balance")
    assert weighing.water_g == 23.0 and "disagrees" in weighing.disagreement and "balance" in weighing.disagreement
    # a small disagreement (a drop on the lip, the 1 g scale's digits) keeps the balance's figure
    assert water_by_difference(300.0, 290.0, 12.5, "balance").water_g == pytest.approx(10.0)


def test_a_hot_dish_pours_readings_missing_a_gram_each_do_not_take_the_beaker_off_the_balance():
    """At 70 °C each pour's reading on the dish's scale misses what evaporated while it poured (about 1 g): over a
    search the readings fall behind the balance by more than a quarter (a KNO3 run at 70 °C: 61.8 g by the balance,
    49.3 g by the pours, and the count stepped back 6 g and the run aborted). Look by look they agree."""
    start, agreed, poured, water = 300.0, None, 0.0, 0.0
    for _ in range(12):
        water += 5.0
        poured += 3.8  # each pour's reading over a gram short
        weighing = water_by_difference(start, start - water, poured, "balance", agreed)
        assert weighing.disagreement is None and weighing.water_g == pytest.approx(water)
        agreed = (weighing.water_g, poured)
    assert water_by_difference(start, start - water, poured, "balance").disagreement  # in all: a quarter apart


def test_the_pours_readings_carry_the_count_on_from_the_last_agreeing_look():
    """The beaker set down off the balance after 40 g: the count goes on from there with the pours' readings since
    then, not from the pours' readings in all (which read 32 g, and would step the count back)."""
    weighing = water_by_difference(300.0, 0.0, 35.0, "balance", since=(40.0, 32.0))
    assert weighing.disagreement and weighing.water_g == pytest.approx(43.0)


def test_an_unweighed_start_is_reconstructed_from_the_first_pours_reading():
    weighing = water_by_difference(None, 280.0, 5.0)
    assert weighing.start_reconstructed and weighing.start_g == 285.0 and weighing.water_g == pytest.approx(5.0)


def test_the_solute_mass_trusts_the_balance_then_the_pours_then_the_layout():
    weights = {
        solid_weight_key("sodium chloride", "before"): 412.35,
        solid_weight_key("sodium chloride", "after"): 407.12,
    }
    poured = poured_into({("dish", "sodium chloride"): 6.0, ("dish", "water"): 3.0, ("other", "sucrose"): 9.0}, "dish")
    assert poured == {"sodium chloride": 6.0, "water": 3.0}
    by_difference = solute_mass("dish", None, None, weights, poured, {})
    assert (by_difference.name, by_difference.mass_g) == ("nacl", pytest.approx(5.23))
    assert by_difference.source["solute_pour_reading_g"] == 6.0
    assert solute_mass("dish", None, None, {}, poured, {}).source["solute_source"].startswith("pour reading")
    assert solute_mass("dish", "nacl", None, {}, {}, {"sodium chloride": 4.0}).mass_g == 4.0
    assert solute_mass("dish", "nacl", 2.5, weights, poured, {}).source == {"solute_source": "solute_g argument"}
    with pytest.raises(InputError, match="which solute"):
        solute_mass("dish", None, None, {}, {"water": 3.0}, {})
    with pytest.raises(InputError, match="how much nacl"):
        solute_mass("dish", "nacl", None, {}, {}, {})


def test_a_solid_pour_that_missed_the_dish_is_no_solute_mass():
    """KNO3 into a 67 mm beaker (seed 2): 62.26 g left the stock, the dish's scale read 32 g; the run had reported
    242 g per 100 g (97.5 % off) from the stock's loss as if it were all in the dish."""
    weights = {
        solid_weight_key("potassium nitrate", "before"): 412.61,
        solid_weight_key("potassium nitrate", "after"): 350.35,
    }
    with pytest.raises(InputError, match=r"62.26 g left the stock .* read 32.00 g .* 30.3 g missed dish"):
        solute_mass("dish", None, None, weights, {"potassium nitrate": 32.0}, {})
    # a digit or two apart is the 1 g scale's own reading: the balance's difference stands
    assert solute_mass("dish", None, None, weights, {"potassium nitrate": 61.0}, {}).mass_g == pytest.approx(62.26)
    assert solute_mass("dish", None, None, weights, {"potassium nitrate": 63.0}, {}).mass_g == pytest.approx(62.26)


def test_the_search_is_blind_unless_the_experiment_gives_an_estimate():
    proc = start_solubility("nacl", 5.0, 0.02)
    assert proc.solute == "nacl" and proc.phase == "coarse" and proc.estimate_g_per_100g is None
    assert proc.next_increment_g == pytest.approx(5.0 / 3.0)  # what a solubility of 300 g/100 g would need
    guided = start_solubility("nacl", 5.0, 0.02, estimate_g_per_100g=40.0)
    assert guided.phase == "fine" and guided.next_increment_g == pytest.approx(0.8 * 500 / 40.0)
    with pytest.raises(InputError, match="estimate"):
        start_solubility("nacl", 5.0, 0.02, estimate_g_per_100g=-3.0)


def test_no_controller_reads_a_handbook_solubility():
    """The search starts from what it sees: nothing under skills/ or chembt/procedures calls the handbook."""
    root = Path(__file__).resolve().parent.parent
    for path in [*sorted((root / "skills").glob("*.py")), *sorted((root / "chembt" / "procedures").glob("*.py"))]:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "chembt.chemistry":
                names = {a.name for a in node.names}
                assert "solubility_g_per_100g" not in names, f"{path.name}:{node.lineno} imports the handbook"
            if isinstance(node, ast.Attribute) and node.attr == "solubility_g_per_100g":
                assert not (isinstance(node.value, ast.Name) and node.value.id == "chemistry"), path.name


def test_the_papers_rule_and_the_recrystallisation_condition():
    assert relative_change([100.0]) is None
    assert relative_change([100.0, 99.0]) == pytest.approx(0.01)
    monitor = RecrystallisationMonitor()
    assert monitor.satisfies(None) and not monitor.satisfies("dissolved") and not monitor.satisfies("crystals")
    for t, (phase, value) in enumerate([("hot", 100.0), ("hot", 40.0), ("hot", 40.2), ("cooling", 60.0)]):
        monitor.observe(phase, value, 60.0 - t, float(t))
    assert monitor.satisfies("dissolved") and monitor.satisfies("crystals")
    with pytest.raises(InputError):
        monitor.satisfies("sometime")


def hot_search(proc: SolubilityProcedure, truth: float, lost_per_round: float) -> SolubilityProcedure:
    """A search at 50 °C whose open dish loses ``lost_per_round`` grams of water each round (seeded noise)."""
    rng = np.random.default_rng(3)
    poured = lost = 0.0
    proc.observe(0.0, 235.0, 50.0)
    for _ in range(80):
        poured += proc.next_increment_g
        lost += lost_per_round
        in_dish = poured - lost
        if proc.observe(in_dish, turbidity(proc.solute_g, in_dish, truth, rng), 50.0, 0.3, evaporated_g=lost):
            break
    return proc


def test_a_hot_dish_losing_water_gets_it_back_on_top_of_each_increment():
    """At 50 °C the open dish loses about a gram a round: the increments make up for it, so the water in the
    dish still grows, and the answer counts the water in the dish (added less lost), not what was poured."""
    truth, lost_per_round = 37.0, 0.9
    proc = hot_search(SolubilityProcedure("nacl", 10.0), truth, lost_per_round)
    assert proc.dissolved
    assert proc.loss_per_round_g() == pytest.approx(lost_per_round)
    result = proc.result()
    assert result["solubility_g_per_100g"] == pytest.approx(truth, rel=0.01)
    assert result["evaporated_g"] > 5.0  # what was poured would have been far off


# -- the water the dish lost, from its own scale (DishLoss) -----------------------------------------------------


class FakeDishScale:
    """The dish on its own 1 g scale, the balance weighing what each pour took from the water beaker: a round is
    a pour (0.5-3 g, a quarter of the way in) and a look at its end (a stirred read, ``sd`` g of noise); the dish
    loses ``loss_per_round`` g of water a round to the air from the first pour on. ``retare``: the scale is zeroed
    before each pour (the old plan), its zero off by a reading's noise."""

    ROUND_S = 180.0

    def __init__(self, seed, loss_per_round, sd=0.5, solute_g=5.0, retare=False):
        self.rng = np.random.default_rng(seed)
        self.rate = loss_per_round / self.ROUND_S
        self.sd, self.solute_g, self.retare = sd, solute_g, retare
        self.t = self.poured = 0.0
        self.wet_since = self.zeroed_at = None
        self.zero = 0.0  # the gross load the display reads zero at
        self.dish = DishLoss()
        self.dish.add(self.t, 0.0, self.reading(), zeroed_at_s=None)  # the look at the dry solute

    def water(self, t):
        return self.poured - (0.0 if self.wet_since is None else self.rate * (t - self.wet_since))

    def reading(self):
        return self.solute_g + self.water(self.t) - self.zero + self.rng.normal(0.0, self.sd)

    def round(self):
        """One pour and one look; the error of the water counted in the dish (g)."""
        duration = self.ROUND_S * self.rng.uniform(0.7, 1.6)
        pour_at = self.t + 0.25 * duration
        if self.retare:
            self.zero = self.solute_g + self.water(pour_at) + self.rng.normal(0.0, self.sd)
            self.zeroed_at = pour_at - 5.0
        self.wet_since = pour_at if self.wet_since is None else self.wet_since
        self.poured += self.rng.uniform(0.5, 3.0)
        self.t += duration
        lost = self.dish.add(self.t, self.poured, self.reading(), self.zeroed_at, pour_at)
        return (self.poured - lost) - self.water(self.t)


@pytest.mark.parametrize("loss_per_round", [0.05, 1.0])  # 20 °C (mostly the scale's noise), 50 °C (the signal)
def test_one_zero_for_the_search_counts_the_water_within_half_a_gram(loss_per_round):
    """The dish's scale keeps one zero for the whole search: each look's reading is an independent measurement
    of what the dish holds, and the fit over all looks finds the loss within half a gram after 30 rounds (per-look
    noise 0.5 g, 10 seeds) where summing 30 round-by-round differences walks off by ~2.7 g."""
    errors, losses = [], []
    for seed in range(10):
        scale = FakeDishScale(seed, loss_per_round)
        error = [scale.round() for _ in range(30)][-1]
        errors.append(error)
        losses.append((scale.dish.loss_g, scale.poured - scale.water(scale.t)))
    assert max(abs(e) for e in errors) < 0.5, errors
    assert all(abs(found - true) < 0.5 for found, true in losses), losses
    assert abs(float(np.mean(errors))) < 0.2  # evaporation does not bias it


def test_a_scale_zeroed_before_each_pour_walks_as_the_old_sum_did():
    """A plan that tares before every pour: each zero starts a new constant (the tare a reading of 0), so the
    estimate is built of round-by-round differences again and walks off by grams over 30 rounds (what one zero
    for the search removes); the re-zeros are still seen (the loss is not the whole of the water poured)."""
    errors = []
    for seed in range(10):
        scale = FakeDishScale(seed, 0.05, retare=True)
        errors.append([scale.round() for _ in range(30)][-1])
        assert len(scale.dish.zeros) == 30
    assert float(np.std(errors)) > 1.5 and max(abs(e) for e in errors) < 10.0, errors


def test_the_dish_never_gains_water_of_itself():
    """Readings that scatter above what was poured say the loss is nothing, not negative."""
    dish = DishLoss()
    dish.add(0.0, 0.0, 5.0)
    for k, reading in enumerate([7.4, 9.6, 11.9, 14.5], start=1):  # 2 g a round poured, the dish reads ever more
        assert dish.add(100.0 * k, 2.0 * k, reading + 5.0) == 0.0
    assert dish.rate_g_per_s == 0.0 and dish.losses() == [0.0] * 5
    assert DishLoss().add(0.0, 3.0, None) == 0.0  # no reading: nothing known lost


def test_a_hot_dish_measured_by_its_one_zero_gives_the_solubility():
    """50 °C: the dish loses ~1 g a round. The search fed by the dish's scale (one zero, 0.5 g per look) with every
    look's water revised as the fit over all looks improves ends within 1.5 % of the truth."""
    errors = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        solute_g, truth, rate = 10.0, 37.0, 1.0 / 180.0
        proc, dish = SolubilityProcedure("nacl", solute_g), DishLoss()
        t = poured = 0.0
        wet = None
        dish.add(t, 0.0, solute_g + rng.normal(0, 0.5))
        proc.observe(0.0, 235.0, 50.0)
        for _ in range(80):
            wet = t + 30.0 if wet is None else wet
            poured += proc.next_increment_g
            t += 180.0
            in_dish = poured - rate * (t - wet)
            lost = dish.add(t, poured, solute_g + in_dish + rng.normal(0, 0.5), None, wet)
            proc.revise_losses(dish.losses()[:-1])
            water = poured - lost
            if proc.observe(water, turbidity(solute_g, in_dish, truth, rng), 50.0, 0.3, evaporated_g=lost):
                break
        assert proc.dissolved
        errors.append(error_pct(proc.result()["solubility_g_per_100g"], truth))
    assert max(abs(e) for e in errors) < 1.5, errors


def test_revised_losses_keep_what_was_poured_and_need_one_per_look():
    proc = SolubilityProcedure("nacl", 5.0)
    proc.observe(0.0, 200.0)
    proc.observe(4.0, 190.0, evaporated_g=0.5)
    proc.revise_losses([0.3, 0.2])  # nothing poured at the dry look: nothing lost there
    assert [(o.water_g, o.evaporated_g) for o in proc.observations] == [(0.0, 0.0), (pytest.approx(4.3), 0.2)]
    with pytest.raises(InputError, match="one per look"):
        proc.revise_losses([0.1])


def test_an_estimate_that_makes_the_first_wet_look_nearly_clear_still_ends():
    """The chemist's estimate 18 % low: the first wet look holds 0.1 g of solid (a reading 13 units above the
    clear level, less than a quarter below it), so the drop from the most turbid wet look never reaches a quarter;
    the clear plateau, far below the look at the dry solute and lower than that first look, ends the search."""
    rng = np.random.default_rng(0)
    proc = SolubilityProcedure("x", 5.0, estimate_g_per_100g=29.5)
    proc.observe(0.0, 235.0, 21.0, 0.3)  # the dry solute
    water = 0.0
    for _ in range(40):
        water += proc.next_increment_g
        if proc.observe(water, turbidity(5.0, water, 36.0, rng), 21.0, 0.3):
            break
    assert proc.dissolved and len(proc.observations) <= 6
    first_wet = proc.observations[1].turbidity
    assert (first_wet - proc.observations[-1].turbidity) / first_wet < proc.policy.very_near_drop
    low, high = proc.interval_g()
    assert low <= 100 * 5.0 / 36.0 <= high


def test_a_look_counts_the_water_the_dish_held_when_the_camera_saw_it():
    """A hot dish losing 0.5 g a minute, weighed a minute after each look's frames: the fit runs on the readings'
    times, and each look's loss is the one at its frames (a minute's evaporation earlier)."""
    dish, rate, wet = DishLoss(), 0.5 / 60.0, 0.0
    dish.add(-100.0, 0.0, 5.0)
    for k in range(1, 8):
        seen, read = 300.0 * k, 300.0 * k + 60.0
        poured = 3.0 * k
        lost = dish.add(read, poured, 5.0 + poured - rate * (read - wet), None, wet, look_s=seen)
        assert lost == pytest.approx(rate * (seen - wet), abs=1e-6)
    assert dish.losses()[1:] == pytest.approx([rate * 300.0 * k for k in range(1, 8)], abs=1e-6)


def test_a_hot_dish_is_full_by_the_water_in_it_not_by_all_that_was_poured():
    """50 °C: a gram a round goes to the air, so the water poured passes the dish's room long before the dish is
    full: the search goes on (the dish holds what is in it) and ends dissolved."""
    truth = 37.0
    proc = hot_search(SolubilityProcedure("nacl", 10.0, max_water_g=35.0), truth, 0.9)
    assert proc.dissolved and not proc.full
    assert proc.water_poured_g > 35.0  # more than the dish holds went in, and as much went to the air
    assert proc.result()["solubility_g_per_100g"] == pytest.approx(truth, rel=0.01)


def test_a_second_dish_is_weighed_from_the_first_dishs_answer():
    from chembt.procedures import second_dish

    coarse = second_dish(6.0, 42.7, 14.5, None, target_water_g=28.0, max_solute_g=45.0)
    assert coarse is not None and coarse.solute_g == pytest.approx(11.96) and "coarse" in coarse.why
    full = second_dish(6.0, None, None, 10.4, target_water_g=28.0, max_solute_g=45.0, min_solute_g=0.5)
    assert full is not None and full.solute_g == pytest.approx(1.46) and "filled" in full.why
    # by default no less than the dish's 1 g scale can meter: 2 g, and none below that
    assert second_dish(6.0, None, None, 10.4, target_water_g=28.0, max_solute_g=45.0).solute_g == 2.0
    assert second_dish(2.0, None, None, 3.3, target_water_g=28.0, max_solute_g=45.0) is None
    assert second_dish(6.0, 20.0, 30.0, None, target_water_g=28.0, max_solute_g=45.0) is None  # fine: it stands
    assert second_dish(0.5, None, None, 1.0, target_water_g=28.0, max_solute_g=45.0, min_solute_g=0.5) is None
    # a very soluble compound: no more than the dish holds, and no second dish that holds no more solute
    assert second_dish(45.0, 290.0, 15.0, None, target_water_g=28.0, max_solute_g=45.0) is None
    with pytest.raises(InputError):
        second_dish(6.0, 20.0, 5.0, None, target_water_g=0.0, max_solute_g=45.0)


def test_a_slurry_falling_a_little_each_dose_is_not_a_long_plateau():
    """Alum at 25 °C, 4.8 g (a curve campaign's seed 0): each 1 g dose dissolves 0.16 g, every pair of looks and
    the last four agree within their noise, but the line through the last seven still falls 11 %: not dissolved."""
    looks = [(0.0, 143.6), (1.17, 135.0), (2.59, 129.1), (2.76, 129.8), (3.97, 130.9), (4.61, 130.6), (5.48, 125.4)]
    looks += [(6.43, 127.7), (7.36, 126.5), (8.57, 124.6), (9.6, 123.8), (10.64, 116.5), (11.69, 117.5)]
    looks += [(12.88, 119.5), (14.09, 112.4), (15.14, 112.9), (16.12, 109.7), (17.03, 108.8), (17.96, 103.7)]
    looks += [(18.98, 104.6), (19.86, 101.3), (20.12, 100.8)]
    proc = SolubilityProcedure("alum", 4.81)
    for water, turbidity in looks:
        proc.observe(water, turbidity, 25.0, spread=1.2)
    assert not proc.dissolved
    # then it clears, and stays clear: a flat line, dissolved
    for water, turbidity in [(22.0, 80.0), (24.5, 60.0), (26.0, 57.0), (27.5, 56.8), (29.0, 57.1), (30.5, 56.9)]:
        proc.observe(water, turbidity, 25.0, spread=1.2)
    assert proc.dissolved


def test_a_fall_stepped_over_in_one_dose_is_not_extrapolated():
    """Alum at 70 °C (a curve campaign, seed 1): milky up to 22.15 g of water, clear at 26.72 g after a dose that came
    out three times too large. Two milky looks give no slope: the end point is the interval's midpoint, not its far end."""
    proc = SolubilityProcedure("alum", 36.92)
    looks = [(0.0, 148.3), (7.89, 147.0), (10.44, 147.0), (12.94, 148.6), (14.05, 147.4), (15.52, 143.4)]
    looks += [(17.63, 146.3), (20.42, 145.2), (22.15, 143.4), (26.72, 58.3), (28.16, 57.8)]
    for water, turbidity in looks:
        proc.observe(water, turbidity, 69.8, spread=0.8)
    assert proc.dissolved
    low, high = proc.interval_g()
    assert (low, high) == (22.15, 26.72)
    assert proc.water_to_dissolve_g() == pytest.approx(0.5 * (low + high))
    assert proc.result()["end_point"] == "midpoint"


ALUM_SLOW_SLURRY = [(0.0, 142.5, 0.82, 0.0), (0.92, 130.7, 1.23, 0.06), (1.83, 123.3, 2.57, 0.16)]
ALUM_SLOW_SLURRY += [(2.74, 122.9, 0.88, 0.25), (3.84, 124.2, 1.97, 0.36), (4.91, 119.7, 1.44, 0.46)]
ALUM_SLOW_SLURRY += [(5.79, 120.9, 0.48, 0.55), (7.92, 116.8, 1.32, 0.65), (8.78, 116.8, 1.38, 0.75)]
ALUM_SLOW_SLURRY += [(9.67, 115.2, 2.35, 0.85), (9.96, 117.5, 0.62, 0.94), (10.86, 113.0, 2.44, 1.04)]
ALUM_SLOW_SLURRY += [(10.82, 113.4, 0.67, 1.13), (11.46, 114.1, 1.35, 1.26), (12.3, 112.5, 0.74, 1.36)]
ALUM_SLOW_SLURRY += [(13.19, 110.5, 1.21, 1.46), (14.11, 107.1, 1.03, 1.55), (15.02, 104.2, 1.3, 1.65)]
ALUM_SLOW_SLURRY += [(15.95, 103.6, 0.91, 1.75), (17.82, 99.7, 0.66, 1.85), (18.76, 97.4, 0.58, 1.95)]
ALUM_SLOW_SLURRY += [(19.64, 95.2, 1.55, 2.05), (20.24, 96.8, 0.74, 2.15), (20.97, 93.8, 1.13, 2.25)]
ALUM_SLOW_SLURRY += [(22.55, 87.1, 0.81, 2.35), (23.15, 87.2, 1.15, 2.45), (24.6, 81.8, 0.83, 2.55)]
ALUM_SLOW_SLURRY += [(25.15, 79.3, 0.72, 2.65), (25.79, 77.6, 1.38, 2.74), (26.03, 76.4, 1.2, 2.84)]
ALUM_SLOW_SLURRY += [(27.22, 71.9, 0.88, 2.94), (28.69, 66.7, 0.46, 3.04), (28.85, 65.7, 0.44, 3.13)]
ALUM_SLOW_SLURRY += [(29.24, 64.5, 0.66, 3.26)]
"""Alum, 3.85 g, at 19 °C (a whole run, panda7, seed 0; water in the dish, turbidity, its standard error, water
evaporated): each gram of water dissolves 0.12 g; the last two looks, 0.4 g of water apart, differ by 1.9 % while
0.19 g of solid is left (the simulator's truth)."""

KNO3_CLEAR_DRIFT = [(0.0, 145.7, 1.89, 0.0), (3.64, 142.3, 1.4, 0.17), (3.55, 142.0, 2.36, 0.3)]
KNO3_CLEAR_DRIFT += [(4.6, 139.1, 2.95, 0.5), (5.71, 139.4, 1.63, 0.66), (6.79, 140.2, 2.22, 0.82)]
KNO3_CLEAR_DRIFT += [(7.79, 139.9, 2.77, 1.03), (8.77, 138.3, 2.25, 1.25), (9.64, 140.8, 1.5, 1.46)]
KNO3_CLEAR_DRIFT += [(10.55, 138.4, 1.95, 1.62), (12.97, 140.9, 1.31, 1.78), (13.82, 131.9, 1.46, 2.0)]
KNO3_CLEAR_DRIFT += [(14.63, 132.7, 1.27, 2.21), (15.53, 129.6, 0.67, 2.45), (15.49, 132.4, 2.22, 2.65)]
KNO3_CLEAR_DRIFT += [(16.38, 130.4, 2.31, 2.86), (16.48, 131.2, 1.42, 3.07), (17.94, 126.0, 1.64, 3.28)]
KNO3_CLEAR_DRIFT += [(19.17, 121.6, 0.99, 3.5), (19.59, 120.4, 2.32, 3.7), (20.82, 117.5, 1.23, 3.92)]
KNO3_CLEAR_DRIFT += [(22.54, 108.1, 2.25, 4.14), (25.1, 87.8, 0.93, 4.48), (25.97, 79.2, 1.72, 4.71)]
KNO3_CLEAR_DRIFT += [(26.9, 69.2, 1.46, 4.92), (27.72, 59.4, 0.38, 5.25), (28.61, 57.1, 0.43, 5.46)]
KNO3_CLEAR_DRIFT += [(29.59, 55.1, 1.23, 5.68)]
"""KNO3, 11.06 g, at 25 °C (a curve campaign, seed 0): clear from 28.61 g on (the simulator's truth), the clear
readings still drifting 2 a gram with the dilution, against 3.2 a gram on average since the most turbid look."""


def test_a_flat_pair_past_the_clear_drop_that_falls_as_fast_as_the_slurry_did_is_not_clear():
    proc = SolubilityProcedure("alum", 3.85)
    for water, turbidity, spread, evaporated in ALUM_SLOW_SLURRY:
        proc.observe(water, turbidity, 19.0, spread=spread, evaporated_g=evaporated)
    assert proc.drop() >= proc.policy.clear_drop and not proc.dissolved
    # then it clears: the readings level off, and the search ends
    for water, turbidity in [(30.3, 60.8), (31.4, 59.4), (32.5, 59.1)]:
        proc.observe(water, turbidity, 19.0, spread=0.6, evaporated_g=3.5)
    assert proc.dissolved


def test_a_clear_solution_drifting_with_the_dilution_is_clear():
    proc = SolubilityProcedure("kno3", 11.06)
    for water, turbidity, spread, evaporated in KNO3_CLEAR_DRIFT[:-1]:
        assert not proc.observe(water, turbidity, 25.0, spread=spread, evaporated_g=evaporated)
    water, turbidity, spread, evaporated = KNO3_CLEAR_DRIFT[-1]
    assert proc.observe(water, turbidity, 25.0, spread=spread, evaporated_g=evaporated)


ALUM_HOT_NEAR_EQUAL_WATER = [
    # alum 70 °C seed 0 in a 100 mL beaker (status6-hot's emulated funnel): the looks of the whole run, (water in the
    # dish, turbidity, its standard error, evaporated by then). Over looks 13-16 the doses just made up what evaporated
    # (21.02, 20.97, 20.85, 21.19 g) while the slurry still dissolved with time; the truth's end is 21.67 g
    (0.00, 145.3, 1.95, 0.00),
    (9.25, 142.4, 2.31, 0.74),
    (10.24, 148.1, 0.87, 1.79),
    (11.71, 143.0, 2.46, 2.86),
    (12.34, 143.8, 3.13, 3.92),
    (13.55, 145.2, 1.16, 4.98),
    (14.58, 145.9, 1.55, 6.05),
    (15.62, 146.5, 2.87, 7.10),
    (16.20, 145.6, 1.63, 8.51),
    (17.31, 145.6, 2.18, 9.57),
    (18.74, 144.6, 1.85, 10.73),
    (19.51, 147.4, 1.58, 11.82),
    (20.30, 146.4, 2.02, 12.88),
    (21.02, 132.4, 2.23, 14.68),
    (20.97, 127.7, 2.43, 16.93),
    (20.85, 112.0, 1.38, 19.66),
    (21.19, 107.6, 0.52, 22.01),
    (23.23, 78.6, 0.90, 23.82),
    (25.12, 79.4, 0.99, 25.47),
    (26.11, 78.6, 0.83, 27.36),
    (27.05, 78.0, 1.20, 28.93),
]


def test_the_end_is_extrapolated_only_through_looks_a_real_dose_of_water_apart():
    """The last two turbid looks 0.34 g apart made a nearly flat line: the end at 22.77 g (161.3 g per 100 g, the
    simulator's truth 169.47, 4.8 % low). Through the last turbid look and the latest one at least half a dose less
    water the end is 21.85 g (168.1, -0.8 %)."""
    proc = SolubilityProcedure("alum", 36.73)
    for water, turbidity, spread, evaporated in ALUM_HOT_NEAR_EQUAL_WATER:
        proc.observe(water, turbidity, 70.0, spread=spread, evaporated_g=evaporated)
    assert proc.dissolved and proc.result()["end_point"] == "extrapolated"
    assert proc.result()["solubility_g_per_100g"] == pytest.approx(169.47, rel=0.015)
