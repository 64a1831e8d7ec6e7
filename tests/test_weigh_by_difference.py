"""The solid's stock weighed before and after its pour: the weigh skill's readings and the mass observe_turbidity takes."""

from __future__ import annotations

from dataclasses import astuple

import py_trees
import pytest

from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.procedures.weighing import BeakerLedger, BeakerReading, solid_by_difference, solid_weight_key
from chembt.resources import tree_file
from chembt.testing.fakes import FakeBackend
from chembt.world.layout import load_lab
from skills.observe_turbidity import JudgeSolubility, ObserveTurbidity, WeighBeaker, WeighWater
from skills.weigh import Weigh

Status = py_trees.common.Status


def run(backend, skill, limit=30.0):
    skill.setup()
    while True:
        skill.tick_once()
        if skill.status != Status.RUNNING:
            return skill.status
        backend.step(0.05)
        assert backend.clock.now() < limit


@pytest.fixture()
def bench():
    clear_blackboard()
    backend = FakeBackend()
    context = SkillContext(backend=backend, lab=load_lab(tree_file("labs/paper_lab.yaml")))
    return backend, context, py_trees.blackboard.Blackboard.storage


def weigh(backend, context, key, grams, settle_s=0.6):
    balance = backend.devices["balance"]
    balance.weight = grams
    balance.settle_until = backend.clock.now() + settle_s  # a load just set down: unstable for a while
    return run(backend, Weigh("weigh", {"key": key, "vessel": "nacl_beaker"}, context))


def test_the_weigh_skill_waits_for_a_stable_reading_and_keeps_it_under_its_key(bench):
    backend, context, storage = bench
    storage["/procedure/weights"] = {"start": 300.0}
    t0 = backend.clock.now()
    assert weigh(backend, context, solid_weight_key("sodium chloride", "before"), 412.347) == Status.SUCCESS
    assert backend.clock.now() - t0 >= 0.6  # not before the balance said stable
    weights = storage["/procedure/weights"]
    assert weights == {
        "start": 300.0,
        "solid:sodium chloride:before": pytest.approx(412.35),
    }  # the water's reading is kept


def test_a_balance_that_never_settles_fails_the_weighing(bench):
    backend, context, _ = bench
    balance = backend.devices["balance"]
    balance.settle_until = 1e9
    skill = Weigh("weigh", {"key": "x", "settle": 1.0}, context)
    assert run(backend, skill) == Status.FAILURE
    assert "did not settle within 1 s" in skill.feedback_message


def test_the_solute_is_what_the_stock_lost_to_the_hundredth_of_a_gram(bench):
    backend, context, storage = bench
    weigh(backend, context, solid_weight_key("sodium chloride", "before"), 412.35)
    weigh(backend, context, solid_weight_key("sodium chloride", "after"), 407.12)
    # the IKA under the dish read the same pour as 6 g (1 g steps, late)
    storage["/pours/total"] = {("dish", "sodium chloride"): 6.0}
    skill = ObserveTurbidity(
        "observe", {"vessel": "dish", "procedure": "solubility", "solute": "sodium chloride"}, context
    )
    name, mass, source = astuple(skill.phase(JudgeSolubility).solute())
    assert (name, mass) == ("nacl", pytest.approx(5.23))
    assert source["solute_source"] == "balance, by difference (0.01 g)"
    assert source["solute_pour_reading_g"] == 6.0 and source["solute_before_g"] == pytest.approx(412.35)


def test_without_both_readings_the_pours_reading_is_the_mass(bench):
    backend, context, storage = bench
    weigh(backend, context, solid_weight_key("potassium alum", "before"), 100.0)  # the second reading never came
    storage["/pours/total"] = {("dish", "potassium alum"): 3.0, ("dish", "water"): 4.0}
    skill = ObserveTurbidity("observe", {"vessel": "dish", "procedure": "solubility"}, context)
    name, mass, source = astuple(skill.phase(JudgeSolubility).solute())
    assert (name, mass) == ("alum", 3.0) and source["solute_source"].startswith("pour reading")


def test_weight_keys_pair_up_by_reagent():
    weights = {
        "start": 300.0,
        solid_weight_key("sucrose", "before"): 80.0,
        solid_weight_key("sucrose", "after"): 75.5,
        solid_weight_key("potassium alum", "before"): 60.0,
        "solid:odd": 1.0,
    }
    found = solid_by_difference(weights)
    assert list(found) == ["sucrose"] and found["sucrose"].mass_g == pytest.approx(4.5)
    with pytest.raises(ValueError):
        solid_weight_key("sucrose", "during")


WATER_ONLY = {"vessel": "dish", "procedure": "solubility", "solute": "sodium chloride", "solute_g": 5.0}
"""An observation whose solute is known (else it is refused before the run), for the water's weighing alone."""


def _water_added(backend, skill, limit=10.0):
    skill.setup()
    skill.initialise()
    phase = skill.phase(WeighWater)
    phase.initialise()
    while (water := phase.water_added()) is None:
        backend.step(0.05)
        assert backend.clock.now() < limit
    return water


def test_water_is_weighed_by_difference_while_the_balance_sees_the_beaker(bench):
    backend, context, storage = bench
    backend.devices["balance"].weight = 284.37
    storage["/procedure/weights"] = {"start": 300.0}
    storage["/pours/total"] = {("dish", "water"): 16.0}  # the dish's 1 g scale, late
    skill = ObserveTurbidity("observe", WATER_ONLY, context)
    assert _water_added(backend, skill) == pytest.approx(15.63)
    assert "/procedure/water_source" not in storage


def test_water_falls_back_to_the_pours_readings_when_the_balance_disagrees(bench):
    """The plan set the water beaker down on the table to free the balance: the balance's difference says
    nothing was poured while the pours read 23 g. The pours' readings are the water from then on, and the
    result says so (a run kept pouring the first increment again and again, to the wrist's limit)."""
    backend, context, storage = bench
    backend.devices["balance"].weight = 0.0  # nothing on it
    storage["/procedure/weights"] = {"start": 0.0}
    storage["/pours/total"] = {("dish", "water"): 23.0}
    skill = ObserveTurbidity("observe", WATER_ONLY, context)
    assert _water_added(backend, skill) == 23.0
    source = storage["/procedure/water_source"]
    assert source["water_source"].startswith("the pours' readings") and "disagrees" in source["water_source_why"]
    backend.devices["balance"].weight = -2.0  # whatever the balance says now, the source stays the pours
    storage["/pours/total"] = {("dish", "water"): 25.0}
    assert _water_added(backend, ObserveTurbidity("observe", WATER_ONLY, context)) == 25.0


def test_the_pours_readings_take_over_where_the_balance_last_agreed(bench):
    """A hot dish's pours read less than the beaker lost (evaporation while pouring): 18 g by the balance against
    15 g by the pours, which agree look by look. Then the beaker leaves the balance: the count goes on from 18 g
    with what the pours read since (2 g), never back to the pours' 17 g in all."""
    backend, context, storage = bench
    storage["/procedure/weights"] = {"start": 300.0}
    for reading, pours in ((291.0, 7.5), (282.0, 15.0)):
        backend.devices["balance"].weight = reading
        storage["/pours/total"] = {("dish", "water"): pours}
        assert _water_added(backend, ObserveTurbidity("observe", WATER_ONLY, context)) == pytest.approx(300.0 - reading)
    assert "/procedure/water_source" not in storage
    backend.devices["balance"].weight = 0.0
    storage["/pours/total"] = {("dish", "water"): 17.0}
    assert _water_added(backend, ObserveTurbidity("observe", WATER_ONLY, context)) == pytest.approx(20.0)
    assert storage["/procedure/water_source"]["from_water_g"] == pytest.approx(18.0)


def _look(backend, storage, evaporate_g_per_s, look_s=200.0):
    """One look of the search: the water beaker read at its start and at its end, evaporating meanwhile."""
    balance = backend.devices["balance"]
    skill = ObserveTurbidity("observe", WATER_ONLY, backend.context)
    skill.setup()
    skill.initialise()
    first = skill.phase(WeighBeaker)
    first.initialise()
    while first.update() == Status.RUNNING:
        backend.step(0.05)
    backend.step(look_s)
    balance.weight -= evaporate_g_per_s * look_s
    last = skill.phase(WeighWater)
    last.initialise()
    while (water := last.water_added()) is None:
        backend.step(0.05)
    return water


def test_the_water_beakers_own_evaporation_is_not_counted_as_water_poured(bench):
    """The water beaker stands open on the balance for a 1.5 h search and loses ~0.8 g/h to the air (1.2-1.45 g a
    70 °C run, counted as poured: 0.2-0.75 g too much water at the end). Read at the start and the end of each look,
    its idle loss is told from the pours: 3 pours of 5 g with the beaker evaporating 7.2 g/h (exaggerated) count
    15.00 g, where its loss since the start is 17.2 g."""
    backend, context, storage = bench
    backend.context = context
    rate = 0.002  # g/s
    balance = backend.devices["balance"]
    balance.weight = 300.0
    assert _look(backend, storage, rate) == 0.0  # the dry look: nothing poured
    for k in range(1, 4):
        backend.step(100.0)  # to the pour, the pour, the stir: the beaker evaporates throughout
        balance.weight -= 5.0 + rate * 100.0
        storage["/pours/total"] = {("dish", "water"): 5.0 * k - 0.3}  # the dish's 1 g scale reads a little less
        storage["/pours/last"] = {
            "vessel": "water_beaker",
            "target": "dish",
            "reagent": "water",
            "done_s": backend.clock.now() - 60.0,
        }
        water = _look(backend, storage, rate)
        assert water == pytest.approx(5.0 * k, abs=0.02)
    assert 300.0 - balance.weight == pytest.approx(17.2)  # what the old count (since the start) said
    assert storage["/procedure/weights"]["start_from"] == "first reading, before any pour"


def test_the_beakers_idle_rate_pools_its_idle_readings_and_leaves_out_jumps():
    """Idle pairs (no pour between) give the rate; a pair that lost more than open water evaporates is no measure."""
    ledger = BeakerLedger()
    for reading in (
        BeakerReading(0.0, 300.0, 0.0),
        BeakerReading(100.0, 299.9, 0.0),  # idle: 0.001 g/s
        BeakerReading(200.0, 289.9, 10.0, 150.0),  # a pour: 10 g, of which 0.1 g to the air
        BeakerReading(300.0, 289.8, 10.0, 150.0),  # idle
        BeakerReading(400.0, 285.0, 10.0, 150.0),  # 4.8 g with no pour seen: no measure of evaporation
    ):
        ledger.add(reading)
    assert ledger.idle_rate_g_per_s == pytest.approx(0.001)
    assert ledger.own_loss_g() == pytest.approx(0.1 + 0.1 + 0.1 + 0.1)


def test_a_later_idle_rate_takes_no_water_back_from_pours_already_counted():
    """The beaker's first idle pairs read almost nothing and a later one 0.03 g: recomputed over every pour, the
    grown rate took water back from pours already counted (the main job, seed 0, once stopped on "water added went
    down from 5.16 g to 5.09 g"). An idle pair adds its own loss to the beaker's and no more."""
    ledger = BeakerLedger()
    for reading in (
        BeakerReading(0.0, 300.0, 0.0),
        BeakerReading(100.0, 300.0, 0.0),  # idle, nothing lost yet (the balance's 0.01 g)
        BeakerReading(200.0, 295.0, 5.0, 150.0),  # a pour
        BeakerReading(300.0, 295.0, 5.0, 150.0),  # idle
        BeakerReading(400.0, 290.0, 10.0, 350.0),  # a pour
    ):
        ledger.add(reading)
    before = ledger.own_loss_g()
    ledger.add(BeakerReading(500.0, 289.97, 10.0, 350.0))  # idle: 0.03 g to the air
    assert ledger.own_loss_g() == pytest.approx(before + 0.03)  # the old ledger charged both pours again: +0.05 g
    ledger.add(BeakerReading(600.0, 284.96, 15.0, 550.0))  # the next pour is charged at the rate known now
    assert ledger.own_loss_g() == pytest.approx(before + 0.03 + 100.0 * 0.03 / 300.0)


def test_the_dish_is_wet_from_the_start_of_the_first_water_pour(bench):
    """The dish evaporates from its first water on: a 42 s first pour that ended at 673.7 s wet it from 631.7 s (its
    end had left 0.25 g of a 100 mL beaker's loss at 70 °C uncounted, alum seed 0)."""
    backend, context, storage = bench
    storage["/pours/last"] = {"target": "dish", "reagent": "water", "done_s": 673.7, "time_s": 42.0}
    skill = ObserveTurbidity("observe", WATER_ONLY, context)
    skill.setup()
    skill.initialise()
    assert skill.phase(JudgeSolubility).wet_since() == pytest.approx(631.7)
