"""observe_turbidity on an in-memory lab whose camera draws the dish as turbid as its undissolved solid."""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from test_turbidity import dish_image

from chembt.backends import base
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.chemistry import solubility_g_per_100g
from chembt.procedures import start_solubility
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
        self.water_g = 0.0
        self.rng = np.random.default_rng(0)

    def turbid(self) -> float:
        undissolved = max(self.solute_g - SOLUBILITY * self.water_g / 100.0, 0.0)
        return 1.0 - math.exp(-5.0 * math.sqrt(undissolved / max(self.water_g, 1e-6)))

    def capture(self) -> base.Image:
        return base.Image(dish_image(self.rng, self.turbid(), bubbles=3), self.clock.now())

    def intrinsics(self):
        return base.CameraIntrinsics(640, 480, np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]))

    def pose(self):
        raise RuntimeError("no pose: the skill must cope")


def run(backend, skill, limit=600.0):
    skill.setup()
    while True:
        skill.tick_once()
        if skill.status != py_trees.common.Status.RUNNING:
            return skill.status
        backend.step(0.05)
        assert backend.clock.now() < limit


def test_solubility_rounds_weigh_by_difference_and_end_dissolved():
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
    storage["/procedure/solubility"] = start_solubility("nacl", 5.0, 21.0, 0.02, prior=True)
    args = {
        "vessel": "dish",
        "procedure": "solubility",
        "solute": "nacl",
        "solute_g": 5.0,
        "frames": 2,
        "settle_s": 0.5,
    }
    first = storage["/procedure/solubility"].next_increment_g
    assert first == pytest.approx(0.8 * 500 / 35.98, rel=0.01)  # the handbook prior at 21 °C
    statuses = []
    for _ in range(20):
        planned = storage.get("/procedure/next_increment") or {"g": first}
        camera.water_g += planned["g"]  # what a pour would add ...
        balance.weight -= planned["g"]  # ... and what the water beaker loses
        statuses.append(run(backend, ObserveTurbidity("observe", args, context)))
        if statuses[-1] == py_trees.common.Status.SUCCESS:
            break
    assert statuses[-1] == py_trees.common.Status.SUCCESS
    assert all(s == py_trees.common.Status.FAILURE for s in statuses[:-1])
    result = storage["/results/solubility"]
    low, high = result["water_interval_g"]
    assert low <= 100 * 5.0 / SOLUBILITY <= high
    assert result["solubility_g_per_100g"] == pytest.approx(SOLUBILITY, rel=0.03)
    assert storage["/results/solubility_g_per_100g"] == result["solubility_g_per_100g"]
    # next to it the handbook's figure at the measured temperature, and the error against it
    literature = solubility_g_per_100g("nacl", result["temperature_c"])
    assert (
        storage["/results/literature_g_per_100g"]
        == result["literature_g_per_100g"]
        == pytest.approx(literature, abs=1e-3)
    )
    assert result["error_pct"] == pytest.approx(
        100 * abs(result["solubility_g_per_100g"] - literature) / literature, abs=1e-3
    )


def test_the_solute_poured_under_its_xdl_name_is_found_by_its_substance_name():
    """The pour records "potassium alum"; the substance is called "alum": its mass is still what was poured."""
    clear_blackboard()
    backend = FakeBackend()
    context = SkillContext(backend=backend, lab=load_lab(tree_file("labs/paper_lab.yaml")))
    py_trees.blackboard.Blackboard.storage["/pours/total"] = {("dish", "potassium alum"): 2.013, ("dish", "water"): 4.0}
    skill = ObserveTurbidity("observe", {"vessel": "dish", "procedure": "solubility"}, context)
    solute = skill.phase(JudgeSolubility).solute()
    assert (solute.name, solute.mass_g) == ("alum", pytest.approx(2.013))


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
