"""A vessel moved out of a stock's way is set down where the arm's own links still reach the vessels to be
picked up next, not only the hand (issue 20.3).

On the long bench the salt is blocked by the ethanol beaker (in front of it) and by the sugar. The old
planner moved the ethanol to (0.42, 0.12): outside the hand's corridor to the sugar (``in_the_way``), but
panda7 holds a vessel with its wrist turned over, links 5-7 sweep wider than the hand, and every approach
to the sugar then met the ethanol (panda_link6); the task planner moved the ethanol, the alum and new
sugar samples in turn (58-87 Fast Downward calls, 13 min). A clearing placement now leaves the vessels
still to be picked up (the stock, the blockers not yet moved) every approach that only the vessels being
moved block now.
"""

from __future__ import annotations

import pytest

from chembt.geometry import frame
from chembt.resources import tree_file
from chembt.robots import load_robot
from chembt.tamp import plan_experiment
from chembt.tamp.samplers import ChemlabSamplers, Pose, Scene
from chembt.tamp.samplers.placement import in_the_way
from chembt.tamp.streams import StreamFailure
from chembt.world.layout import load_lab
from chembt.xdl import parse_file

MOVED, NEXT, STOCK = "ethanol_beaker", "sucrose_beaker", "nacl_beaker"
OLD_SPOT = (0.42, 0.12)  # where the old planner set the ethanol down (seed 0)
WRIST = {"panda_link5", "panda_link6", "panda_link7"}


def long_bench(robot: str = "panda7") -> ChemlabSamplers:
    lab = load_lab(tree_file("labs/long_bench.yaml"))
    arm = load_robot(robot)
    samplers = ChemlabSamplers(arm, lab, Scene.from_lab(lab, arm.home), rng=0)
    samplers.keep_clear.add(STOCK)  # as the planner's clearing goals do
    samplers.serve({NEXT, STOCK}, {MOVED, NEXT})  # the ethanol moved first, the sugar next
    return samplers


def test_the_corridor_rule_allows_a_spot_where_panda7s_wrist_meets_every_approach_to_the_sugar():
    samplers = long_bench()
    model = samplers.model
    vessels = model.lab.vessels
    sugar = model.scene.poses[NEXT][:3, 3]
    assert not in_the_way(*OLD_SPOT, vessels[MOVED].radius_m + 0.02, sugar, vessels[NEXT].radius_m, model.base[:2, 3])
    T = frame((*OLD_SPOT, 0.0))
    kept = samplers.placements.kept(NEXT)
    assert kept  # the sugar has approaches that only the ethanol (where it stands) blocks now
    contacts = {link for path in kept for pair in samplers.ik.collisions.hit(path, MOVED, T) or [] for link in pair}
    assert contacts & WRIST  # the arm's wrist, not the hand, meets it there
    assert samplers.placements.blocks(MOVED, Pose(MOVED, T)) is None  # so the spot is refused
    samplers.serve()
    assert samplers.placements.blocks(MOVED, Pose(MOVED, T)) == 0  # outside a clearing nothing is checked


def test_a_clearing_placement_leaves_the_sugar_and_the_salt_every_approach():
    samplers = long_bench()
    sugar, salt = list(samplers.placements.kept(NEXT)), list(samplers.placements.kept(STOCK))
    assert sugar and salt
    spot = next(item[0] for item in samplers.placements.sample(MOVED, "table") if not isinstance(item, StreamFailure))
    samplers.model.scene.poses[MOVED] = spot.T  # the ethanol set down there
    samplers.scene_updated()
    for vessel in (NEXT, STOCK):
        samplers.ik.approaches(vessel)  # the same approaches (the arm's states), what stands in their way now
    assert all(not path.blockers for path in sugar)
    assert all(path.blockers <= {NEXT} for path in salt)  # only the sugar, moved next


@pytest.mark.slow
def test_panda7_plans_nacl_on_the_long_bench():
    lab = load_lab(tree_file("labs/long_bench.yaml"))
    plan = plan_experiment(parse_file(tree_file("solubility_nacl.xdl")), lab, "panda7", seed=0)
    assert plan.stats["blockers_moved"] == [MOVED, NEXT]
    assert plan.stats["fd_calls"] <= 12 and plan.stats["planning_effort_s"] < 12.0  # old: 58 calls, 58 s, 13 min
