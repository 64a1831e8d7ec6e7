"""Two vessels that box each other in on a 10 cm approach: the pick tries the vessel's own stand-off (issue 20).

On the compact bench as panda7's look-around saw it (seed 0) the salt's approaches from the planner's 10 cm
pre-grasp either met the hotplate (panda_link7) or ran into the sugar, and the sugar's ran into the salt or
met the balance: neither could be moved first, and the planner looped on "move sucrose_beaker out of the way
of nacl_beaker" until its budget ran out (no plan in 600 s). The pick skill itself stands off by
chembt.world.glassware.approach_distance (the fingertips 3 cm clear of the wall: 6.5 cm for these beakers);
from there the salt's approach at +20 degrees is clear.
"""

from __future__ import annotations

import numpy as np
import pytest

from chembt.geometry import frame
from chembt.resources import tree_file
from chembt.robots import load_robot
from chembt.tamp import plan_experiment
from chembt.tamp.samplers import ChemlabSamplers, Scene
from chembt.tamp.samplers.ik import APPROACH_M
from chembt.world.glassware import approach_distance
from chembt.world.layout import load_lab
from chembt.xdl import parse_file

# the believed poses at the plan node of `chembt run --lab trees/labs/compact_bench.yaml --robot panda7 --seed 0`
# (x, y, z of the bottom centre, yaw)
PERCEIVED = {
    "dish": (0.4565831856555861, -0.20465375241866143, 0.10506984967571635, -0.07687414485633799),
    "water_beaker": (0.3511167697034573, 0.362044538908589, 0.08036441496360744, 0.08981587204329791),
    "nacl_beaker": (0.6274930817777827, 0.016138821328478537, 6.20763093381196e-05, -0.04275785065951224),
    "sucrose_beaker": (0.6175924215959137, 0.11409044735481794, 0.001021916383730113, 0.07961122138374832),
    "alum_beaker": (0.6981343911590079, 0.21900304800901393, 0.0004723067736949725, 0.10751527916208212),
}


def perceived() -> dict[str, np.ndarray]:
    return {v: frame((x, y, z), yaw) for v, (x, y, z, yaw) in PERCEIVED.items()}


def test_the_salt_is_reached_from_its_own_stand_off_where_the_10_cm_approaches_are_boxed_in():
    lab = load_lab(tree_file("labs/compact_bench.yaml"))
    arm = load_robot("panda7")
    samplers = ChemlabSamplers(arm, lab, Scene.from_lab(lab, arm.home, perceived()), rng=0)
    assert samplers.obstruction("nacl_beaker") == frozenset()  # old: {sucrose_beaker, water_beaker}
    clear = [path for path in samplers.ik.approaches("nacl_beaker") if path.clear]
    assert clear
    stand_off = approach_distance(lab.vessels["nacl_beaker"].radius_m)
    assert stand_off < APPROACH_M
    for path in clear:  # each clear one stands off by the vessel's own distance, along the approach
        assert path.close_in
        p_pre = arm.fk(path.q_pre, "tcp")[:3, 3]
        p_grasp = arm.fk(path.q_grasp, "tcp")[:3, 3]
        assert np.linalg.norm(p_grasp - p_pre) == pytest.approx(stand_off, abs=2e-3)


@pytest.mark.slow
def test_panda7_plans_nacl_on_the_compact_bench_as_perceived():
    lab = load_lab(tree_file("labs/compact_bench.yaml"))
    plan = plan_experiment(
        parse_file(tree_file("solubility_nacl.xdl")), lab, "panda7", seed=0, time_budget=20.0, poses=perceived()
    )
    assert plan.stats["blockers_moved"] == []  # the salt picked up where it stands
    assert plan.stats["fd_calls"] <= 7 and plan.stats["planning_effort_s"] < 3.0  # old: no plan in 600 s
