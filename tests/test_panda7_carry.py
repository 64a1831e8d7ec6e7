"""An upright carry that no straight or raised way connects is drawn in towards the base (issue 20 item 3).

On the cluttered bench the water beaker's carry from the balance to the pour over the hotplate's dish
runs, straight, into the 22 cm stock bottle beside the hotplate: too tall to lift over, and RRTConnect
found no upright way round it in 1.5 + 0.5 s, 15 times (28 of panda7's 34 s of planning effort, 24 Fast
Downward calls). Drawn 8 cm in towards the base's axis at both ends, the carry is three projected
lines.
"""

from __future__ import annotations

from test_tamp_chemlab import samples, streams_for  # tests/ is on sys.path (rootdir-relative test modules)

from chembt.motion.checks import max_tilt
from chembt.resources import tree_file
from chembt.tamp import plan_experiment
from chembt.tamp.samplers import Motion, Pose
from chembt.tamp.streams import StreamFailure
from chembt.world.layout import load_lab
from chembt.xdl import parse_file


def test_the_water_is_carried_round_the_stock_bottle_on_the_first_call():
    cs, lab, robot, scene = streams_for("paper_lab_clutter", "panda7")
    (grasp,) = samples(cs.grasps.sample("water_beaker"), 1)[0]
    pick = samples(cs.ik.sample("water_beaker", Pose("water_beaker", scene.poses["water_beaker"]), grasp), 1)[0]
    assert pick[2].clear
    (pour,) = samples(cs.pours.sample("water_beaker", grasp, "dish", Pose("dish", scene.poses["dish"])), 1)[0]
    first = next(iter(cs.motions.plan_holding(pick[1], pour, "water_beaker", grasp)))
    assert not isinstance(first, StreamFailure), first  # the old code: "rrtconnect found no upright path"
    (motion,) = first
    assert isinstance(motion, Motion) and motion.constrained
    traj = motion.trajectory
    assert traj.meta["planner"] == "drawn-in carry"
    assert abs(traj.positions[0] - pick[1].q).max() < 1e-9 and abs(traj.positions[-1] - pour.q).max() < 1e-9
    assert max_tilt(robot, traj, traj.meta["link"], traj.meta["upright_axis_in_link"]) <= 0.1  # upright all the way


def test_panda7_plans_the_cluttered_bench_without_searching_round_the_bottle():
    """Was 24 Fast Downward calls, 38 motions and 34 s of effort (panda8: 7 calls, 2.0 s)."""
    lab = load_lab(tree_file("labs/paper_lab_clutter.yaml"))
    plan = plan_experiment(parse_file(tree_file("solubility_nacl.xdl")), lab, "panda7", seed=0)
    assert plan.stats["fd_calls"] <= 8
    assert plan.stats["planning_effort_s"] < 6.0
