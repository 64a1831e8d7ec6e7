"""The 7-joint arm keeps every joint off its limits at a side grasp and its lift (issue 20 item 3).

On the paper bench as the look-around saw it (seed 0: the water beaker 9 mm nearer the robot, the
sugar 26 mm nearer the salt), the salt's spot on the balance is 4 cm further out than on the layout's
poses (0.64 m from the base). The first IK solutions there hold the grasp with the shoulder (joint 2)
and the turned-over wrist (joint 5) at their limits, 0.00-0.01 rad at the lift, and the motion
planner's raised carry (lift first, then carry over the sugar) refuses an end pinned at a limit:
RRTConnect found no upright carry in 6 s, and the task planner moved the sugar aside instead (18 Fast
Downward calls, 8.8 s of effort, against 6 and 1.5 s on the layout's poses). Moved along the arm's
self-motion (the same pose), both joints have room and the carry is found at once.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_tamp_chemlab import samples  # tests/ is on sys.path (rootdir-relative test modules)

from chembt.geometry import frame
from chembt.resources import tree_file
from chembt.robots import load_robot
from chembt.robots.ik import joint_room, widen_room
from chembt.tamp import plan_experiment
from chembt.tamp.samplers import ChemlabSamplers, Pose, Scene
from chembt.world.layout import load_lab
from chembt.xdl import parse_file

# the paper bench as seed 0's look-around saw it with panda7: vessel -> (x, y, z, yaw) of its bottom centre
PERCEIVED = {
    "dish": (0.5166, -0.2847, 0.1049, -0.0777),
    "water_beaker": (0.4911, 0.302, 0.0804, 0.0892),
    "nacl_beaker": (0.6174, -0.0341, 0.0002, -0.0429),
    "sucrose_beaker": (0.6185, 0.0737, 0.0006, 0.0817),
    "alum_beaker": (0.3085, -0.4712, 0.0002, 0.1067),
}
SALT_ON_BALANCE = (0.601, 0.221)  # the balance spot the planner chooses for the salt on that scene
PINNED_RAD = 0.02  # an end of a carry this near a limit leaves the motion planner's raised carry no room


def perceived_poses() -> dict[str, np.ndarray]:
    return {vid: frame((x, y, z), yaw) for vid, (x, y, z, yaw) in PERCEIVED.items()}


@pytest.fixture(scope="module")
def perceived7():
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    robot = load_robot("panda7")
    return ChemlabSamplers(robot, lab, Scene.from_lab(lab, robot.home, perceived_poses()), rng=0), lab, robot


def test_the_salt_on_the_perceived_balance_is_held_and_lifted_with_every_joint_off_its_limits(perceived7):
    cs, lab, robot = perceived7
    (grasp,) = samples(cs.grasps.sample("nacl_beaker"), 1)[0]
    pose = Pose("nacl_beaker", frame((*SALT_ON_BALANCE, lab.devices["balance"].top_height_m)))
    paths = [s[2] for s in samples(cs.ik.sample("nacl_beaker", pose, grasp), 4)]
    clear = [p for p in paths if p.clear]
    assert clear, "the spot must stay graspable (the premise)"
    for p in clear:  # the old code: joint 5 at 0.00-0.08 rad, joint 2 at 0.01-0.09 rad from their limits
        for q, what in ((p.q_grasp, "grasp"), (p.q_lift, "lift")):
            room = joint_room(robot, q)
            assert room.min() >= PINNED_RAD, (
                f"{what}: joint {int(room.argmin()) + 1} {room.min():.3f} rad from its limit"
            )
            assert robot.on_side_grasp_branch(q)
        assert np.abs(robot.fk(p.q_grasp) - cs.model.to_base(p.T_world_tcp)).max() < 1e-5  # the same grasp pose


def test_widen_room_keeps_the_pose_and_raises_the_least_room(perceived7):
    cs, lab, robot = perceived7
    (grasp,) = samples(cs.grasps.sample("nacl_beaker"), 1)[0]
    bottom = np.array([*SALT_ON_BALANCE, lab.devices["balance"].top_height_m + grasp.side.height_m])
    T_world = frame(bottom, cs.model.bearing(bottom)) @ np.linalg.inv(grasp.side.T_tcp_grasped)
    T = cs.model.to_base(T_world)
    found = [
        q
        for rng in range(4)
        for q in robot.ik(T, "tcp", q_seed=robot.side_grasp_seed(T), n_solutions=4, rng=rng, timeout=0.5)
        if robot.on_side_grasp_branch(q)
    ]
    q0 = min(found, key=lambda q: joint_room(robot, q).min())
    assert joint_room(robot, q0).min() < 0.05, "some solution here is near a limit (the premise)"
    q = widen_room(robot, q0, T, 0.3)
    assert np.abs(robot.fk(q) - T).max() < 1e-5
    assert robot.within_limits(q)
    assert joint_room(robot, q).min() > joint_room(robot, q0).min() + 0.1
    # a configuration with the room already is left as it is
    assert np.array_equal(widen_room(robot, q, T, joint_room(robot, q).min() - 0.01), q)


def test_panda7_plans_the_perceived_paper_bench_as_cheaply_as_the_layout():
    """Was 18 Fast Downward calls, 19 motions and 8.8 s of effort (6, 6 and 1.5 s on the layout's poses)."""
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    experiment = parse_file(tree_file("solubility_nacl.xdl"))
    plan = plan_experiment(experiment, lab, "panda7", seed=0, poses=perceived_poses())
    assert plan.stats["fd_calls"] <= 6
    assert plan.stats["motion_plans"] <= 6
    assert plan.stats["planning_effort_s"] < 2.5
