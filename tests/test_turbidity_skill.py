"""observe_turbidity on an in-memory lab whose camera draws the dish as turbid as its undissolved solid."""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from test_turbidity import dish_image

from chembt.backends import base
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.errors import DeviceError
from chembt.resources import tree_file
from chembt.testing.fakes import FakeBackend
from chembt.world.layout import load_lab
from skills.observe_turbidity import JudgeSolubility, ObserveTurbidity

SOLUBILITY = 36.0  # this test's solute, g per 100 g water


class DishCamera(base.Camera):
    """Draws the dish: milky while solid is undissolved, clear once it is all dissolved."""

    def __init__(self, clock, lab):
        self.clock = clock
        self.solute_g = 5.0
        self.water_g = 0.0  # poured in
        self.rng = np.random.default_rng(0)
        self.evaporation_g_per_s = 0.0  # the open dish loses water to the air, from the first water on
        self.wet_since: float | None = None

    def lost_g(self) -> float:
        """What has evaporated by now."""
        return 0.0 if self.wet_since is None else self.evaporation_g_per_s * (self.clock.now() - self.wet_since)

    def water_now(self) -> float:
        return max(self.water_g - self.lost_g(), 0.0)

    def turbid(self) -> float:
        """A layer of crystals as Beer-Lambert sees it (a finite slope at no solid, as the simulator renders it)."""
        undissolved = max(self.solute_g - SOLUBILITY * self.water_now() / 100.0, 0.0)
        return 1.0 - math.exp(-1.0 * undissolved)

    def capture(self) -> base.Image:
        return base.Image(dish_image(self.rng, self.turbid(), bubbles=3), self.clock.now())

    def intrinsics(self):
        return base.CameraIntrinsics(640, 480, np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]))

    def pose(self):
        raise RuntimeError("no pose: the skill must cope")


def run(backend, skill, limit=600.0):
    skill.setup()
    start = backend.clock.now()
    while True:
        skill.tick_once()
        if skill.status != py_trees.common.Status.RUNNING:
            return skill.status
        backend.step(0.05)
        assert backend.clock.now() - start < limit


def dithered(plate, rng, camera=None):
    """The dish's 1 g scale with the vibration of the stirring bar on its display (the simulator's IKA has it),
    less what ``camera``'s dish has evaporated."""

    def read_weight():
        load = plate.weight - (camera.lost_g() if camera is not None else 0.0)
        value = float(round(load - plate.offset + rng.normal(0.0, 0.6 if plate.stirring else 0.05)))
        return base.Reading(value, "g", True, plate.clock.now())

    plate.read_weight = read_weight


@pytest.mark.parametrize("estimate, retare", [(None, False), (30.0, False), (None, True)])
def test_solubility_rounds_weigh_by_difference_and_end_dissolved(estimate, retare):
    """Blind (the search starts from a look at the dry solute) or from the chemist's estimate (here 17 % low):
    the answer is measured, and no handbook figure is in the results. The dish loses about 0.1 g of water a round
    to the air: its own scale (one zero for the whole search, as the plan tares it once) says how much, and the
    answer counts the water left. ``retare``: a plan that zeroes the dish's scale before each pour (the tare skill
    says when), which the loss's fit takes as a new zero each round."""
    clear_blackboard()
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    backend = FakeBackend()
    camera = DishCamera(backend.clock, lab)
    backend.camera = camera
    balance = backend.devices["balance"]
    balance.weight = 300.0
    context = SkillContext(backend=backend, lab=lab)
    storage = py_trees.blackboard.Blackboard.storage
    storage["/procedure/weights"] = {"start": 300.0}
    plate = backend.devices["hotplate"]
    dithered(plate, np.random.default_rng(1), camera)
    camera.evaporation_g_per_s = 0.1 / 60.0  # about 0.1 g a round
    plate.weight = 5.0  # the solute in the dish
    args = {
        "vessel": "dish",
        "procedure": "solubility",
        "solute": "nacl",
        "solute_g": 5.0,
        "frames": 2,
        "settle_s": 0.5,
        "estimate": estimate,
    }
    statuses = [run(backend, ObserveTurbidity("observe the dry solute", args, context))]
    first = storage["/procedure/solubility"].next_increment_g
    if estimate is None:
        assert first == pytest.approx(5.0 / 3.0)  # the water a solubility of 300 g/100 g would need
    else:
        assert first == pytest.approx(0.8 * 500 / estimate)
    for _ in range(40):
        planned = storage["/procedure/next_increment"]
        backend.clock.t += 10.0  # to the water beaker and over the dish
        camera.water_g += planned["g"]  # what a pour would add ...
        plate.weight += planned["g"]
        balance.weight -= planned["g"]  # ... and what the water beaker loses
        camera.wet_since = backend.clock.now() if camera.wet_since is None else camera.wet_since
        if retare:  # the scale reads zero now, and the tare skill would say when
            plate.offset = plate.weight - planned["g"] - camera.lost_g()
            storage["/scales/zeroed"] = {"hotplate": backend.clock.now()}
        storage["/pours/last"] = {
            "target": "dish",
            "reagent": "water",
            "done_s": backend.clock.now(),
        }  # the pour's record
        backend.clock.t += 20.0  # back to the view
        statuses.append(run(backend, ObserveTurbidity("observe", args, context)))
        if statuses[-1] == py_trees.common.Status.SUCCESS:
            break
    assert statuses[-1] == py_trees.common.Status.SUCCESS
    assert all(s == py_trees.common.Status.FAILURE for s in statuses[:-1])
    result = storage["/results/solubility"]
    low, high = result["water_interval_g"]
    assert low <= 100 * 5.0 / SOLUBILITY <= high + 0.2  # the clear band: a few mg not told from clear
    # re-zeroed each round, each round's ~1 g difference keeps the 1 g display's rounding bias (~0.05 g a round here)
    assert result["solubility_g_per_100g"] == pytest.approx(SOLUBILITY, rel=0.05 if retare else 0.03)
    assert storage["/results/solubility_g_per_100g"] == result["solubility_g_per_100g"]
    assert result["estimate_g_per_100g"] == estimate
    first_clear = storage["/procedure/solubility"]._first_clear_index()
    look = storage["/procedure/dish_loss"].looks[first_clear]  # one look of the dish per observation
    truly_lost = camera.evaporation_g_per_s * (look.time_s - camera.wet_since)
    assert truly_lost > 0.3 and result["evaporated_g"] == pytest.approx(truly_lost, abs=0.6 if retare else 0.3)
    assert "literature_g_per_100g" not in result and "/results/literature_g_per_100g" not in storage


def test_a_look_waits_for_the_probe_to_come_back_to_the_setpoint():
    """Cold water cooled the hot dish: the look is judged once the probe is within 1 °C of the heat step's
    setpoint, stirring meanwhile, and the result reports the temperature measured then."""
    clear_blackboard()
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    backend = FakeBackend()
    backend.camera = DishCamera(backend.clock, lab)
    backend.camera.water_g = 3.0
    plate = backend.devices["hotplate"]
    plate.set_temperature(50.0)
    plate.start_heater()
    plate.temperature = 44.0  # just after cold water went in
    context = SkillContext(backend=backend, lab=lab)
    storage = py_trees.blackboard.Blackboard.storage
    storage["/state/heat_setpoint"] = {"device": "hotplate", "setpoint_c": 50.0}
    args = {"vessel": "dish", "procedure": "solubility", "solute": "nacl", "solute_g": 5.0, "frames": 2}
    skill = ObserveTurbidity("observe", args, context)
    assert run(backend, skill, limit=3600.0) == py_trees.common.Status.FAILURE  # turbid: more water
    proc = storage["/procedure/solubility"]
    assert proc.observations[-1].temperature_c == pytest.approx(50.0, abs=1.0)
    assert plate.stirring is False and plate.speed_setpoint > 0  # it stirred while the dish warmed back, then stopped


def test_the_solute_poured_under_its_xdl_name_is_found_by_its_substance_name():
    """The pour records "potassium alum"; the substance is called "alum": its mass is still what was poured."""
    clear_blackboard()
    backend = FakeBackend()
    context = SkillContext(backend=backend, lab=load_lab(tree_file("labs/paper_lab.yaml")))
    py_trees.blackboard.Blackboard.storage["/pours/total"] = {("dish", "potassium alum"): 2.013, ("dish", "water"): 4.0}
    skill = ObserveTurbidity("observe", {"vessel": "dish", "procedure": "solubility"}, context)
    solute = skill.phase(JudgeSolubility).solute()
    assert (solute.name, solute.mass_g) == ("alum", pytest.approx(2.013))


def test_a_solid_pour_that_missed_the_dish_stops_the_run_naming_the_dish():
    """The stock lost 62.26 g on the balance, the dish's scale read 32 g: a fault of this run (DeviceError), said
    without an input file's place."""
    clear_blackboard()
    backend = FakeBackend()
    context = SkillContext(backend=backend, lab=load_lab(tree_file("labs/paper_lab.yaml")))
    storage = py_trees.blackboard.Blackboard.storage
    storage["/pours/total"] = {("dish", "potassium nitrate"): 32.0}
    storage["/procedure/weights"] = {"solid:potassium nitrate:before": 412.61, "solid:potassium nitrate:after": 350.35}
    skill = ObserveTurbidity("observe", {"vessel": "dish", "procedure": "solubility"}, context)
    with pytest.raises(DeviceError, match=r"^observe_turbidity at dish: kno3: 62.26 g left the stock .* missed dish"):
        skill.phase(JudgeSolubility).solute()


def test_plain_rule_compares_successive_observations():
    clear_blackboard()
    backend = FakeBackend()
    camera = DishCamera(backend.clock, None)
    camera.water_g = 100.0  # all dissolved: the same clear dish twice
    backend.camera = camera
    context = SkillContext(backend=backend)
    args = {"vessel": "dish", "procedure": "none", "frames": 2, "settle_s": 0.1}
    assert (
        run(backend, ObserveTurbidity("look", args, context)) == py_trees.common.Status.FAILURE
    )  # nothing to compare yet
    assert run(backend, ObserveTurbidity("look", args, context)) == py_trees.common.Status.SUCCESS
    assert len(py_trees.blackboard.Blackboard.storage["/turbidity/history"]) == 2
