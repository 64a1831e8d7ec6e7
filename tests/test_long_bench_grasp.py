"""A spot offered to set a vessel down is reached by the grasp the plan then holds it with (issue 20).

On the long bench panda8 moves the ethanol beaker out of the salt's way. Its first spot, past the
hotplate, was accepted because *some* grasp reached it (the ethanol's higher grasp, or a lucky IK
draw of the lower one); the plan held the ethanol by the lower grasp, whose IK there then failed
("approach at yaw -90 deg collides (panda_link7-hotplate)"), and Fast Downward was called four more
times (8 -> 12 calls). Now a placement checks the grasps the planner has been handed
(GraspSampler.bound) first, and the pick it found there goes with the pose (Pose.reached), offered
by the IK stream for that grasp where a fresh IK draw misses it.
"""

from __future__ import annotations

import pytest

from chembt.resources import tree_file
from chembt.robots import load_robot
from chembt.tamp import plan_experiment
from chembt.tamp.samplers import ChemlabSamplers, Scene
from chembt.tamp.streams import StreamFailure
from chembt.world.layout import load_lab
from chembt.xdl import parse_file

MOVED, NEXT, STOCK = "ethanol_beaker", "sucrose_beaker", "nacl_beaker"


def clearing(robot: str) -> ChemlabSamplers:
    """The samplers as the planner's first clearing goal on the long bench leaves them (the ethanol moved first)."""
    lab = load_lab(tree_file("labs/long_bench.yaml"))
    arm = load_robot(robot)
    samplers = ChemlabSamplers(arm, lab, Scene.from_lab(lab, arm.home), rng=0)
    assert samplers.obstruction(STOCK) == {MOVED, NEXT}
    samplers.keep_clear.add(STOCK)
    samplers.serve({NEXT, STOCK}, {MOVED, NEXT})
    return samplers


def first(items):
    return next(item for item in items if not isinstance(item, StreamFailure))


def test_the_grasps_a_plan_can_hold_a_vessel_by_are_those_the_planner_was_handed():
    samplers = clearing("panda8")
    grasps = samplers.grasps
    made = grasps.grasps(MOVED)
    assert len(made) >= 2 and grasps.grasps(MOVED)[0] is made[0]  # the same objects for the same fill
    assert grasps.bound(MOVED) == [made[0]]  # none handed over yet: the first the planner will get
    stream = grasps.sample(MOVED)
    (g1,) = next(stream)
    assert g1 is made[0] and grasps.bound(MOVED) == [made[0]]
    (g2,) = next(stream)
    assert g2 is made[1] and grasps.bound(MOVED) == made[:2]


@pytest.mark.parametrize("robot", ["panda8", "panda7"])
def test_the_first_clearing_spot_is_reached_by_the_grasp_the_plan_holds_the_vessel_by(robot):
    samplers = clearing(robot)
    (grasp,) = first(samplers.grasps.sample(MOVED))  # the one grasp the planner has when it sets the ethanol down
    (spot,) = first(samplers.placements.sample(MOVED, "table"))
    assert grasp in spot.reached  # the pick that made the spot acceptable was found with that grasp
    pick = next(samplers.ik.sample(MOVED, spot, grasp))
    assert not isinstance(pick, StreamFailure) and pick[2].clear  # old (panda8): the IK failed at the hotplate


@pytest.mark.slow
def test_panda8_plans_nacl_on_the_long_bench_in_as_few_calls_as_before_the_clearing_check():
    lab = load_lab(tree_file("labs/long_bench.yaml"))
    plan = plan_experiment(parse_file(tree_file("solubility_nacl.xdl")), lab, "panda8", seed=0)
    assert plan.stats["blockers_moved"] == [MOVED, NEXT]
    assert plan.stats["fd_calls"] <= 8 and plan.stats["motion_plans"] <= 10  # 8a8baae: 12 calls, 15 motions
