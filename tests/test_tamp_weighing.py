"""A solid weighed by difference: planned onto the balance and back, or the pour's reading where the balance has no room."""

from __future__ import annotations

import dataclasses

import numpy as np

from chembt.resources import tree_file
from chembt.tamp import plan_experiment
from chembt.world.layout import load_lab
from chembt.xdl import parse_file


def test_a_full_balance_falls_back_to_the_pours_reading_and_says_why():
    experiment = parse_file(tree_file("solubility_nacl.xdl"))
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    # a balance just big enough for the water beaker: the salt's beaker has no room beside it
    lab.devices["balance"] = dataclasses.replace(lab.devices["balance"], size_m=(0.12, 0.12, 0.08))
    plan = plan_experiment(experiment, lab, "panda8", seed=0, time_budget=120)
    names = [a.name for a in plan.actions()]
    assert "weigh" not in names and "pour" in names
    first = plan.goals[0]
    assert first.description.startswith("AddSolid")
    place = [a for a in first.items if a.name == "place"][-1]
    assert np.allclose(np.array(place.args["pose"])[:2, 3], lab.vessels["nacl_beaker"].pose[:2, 3])  # back on the table
    weighing = plan.stats["solute_weighing"]["sodium chloride"]
    assert weighing["by"].startswith("pour reading") and "no room on the top of balance" in weighing["why"]
