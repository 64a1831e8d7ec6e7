"""The 7-joint arm's last joint keeps room at a side grasp (issue 20 item 3).

panda7 holds a vessel upright with its wrist turned over, and turns it level with joint 7
while the arm carries it. On the mirrored bench the only approach to the balance's top clear
of the water beaker is 40 deg right of the base's bearing, where the first IK solution left
joint 7 0.12-0.17 rad from its -2.8973 limit: the upright carry there cost 2 of the plan's
5 s of effort and four extra motions. The same pose is held, further along the arm's
self-motion, with joint 7 0.45 rad from it: side grasps are now offered from there.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_tamp_chemlab import samples, streams_for  # tests/ is on sys.path (rootdir-relative test modules)

from chembt.geometry import frame
from chembt.resources import tree_file
from chembt.robots.ik import free_joint
from chembt.tamp import plan_experiment
from chembt.world.layout import load_lab
from chembt.xdl import parse_file

SALT_ON_BALANCE = (0.601, -0.239)  # where the planner sets the salt on the mirrored bench's balance (seed 0)
HEADING_OFFSET = -0.7  # the one approach there clear of the water beaker (scene.YAW_OFFSETS)


@pytest.fixture(scope="module")
def mirrored7():
    return streams_for("mirrored_lab", "panda7")


def joint7_room(robot, q) -> float:
    return float(min(q[6] - robot.lower[6], robot.upper[6] - q[6]))


def salt_grasp_on_balance(cs, lab):
    """The world TCP pose holding the salt on the balance's top, approached at the diagnosed heading."""
    (grasp,) = samples(cs.grasps.sample("salt"), 1)[0]
    bottom = np.array([*SALT_ON_BALANCE, lab.devices["balance"].top_height_m])
    yaw = cs.model.bearing(bottom) + HEADING_OFFSET
    T_grasped = frame(bottom + np.array([0.0, 0.0, grasp.side.height_m]), yaw)
    return T_grasped @ np.linalg.inv(grasp.side.T_tcp_grasped)


def test_side_grasp_on_the_mirrored_balance_leaves_joint_7_room(mirrored7):
    cs, lab, robot, _ = mirrored7
    T_tcp = salt_grasp_on_balance(cs, lab)
    found = 0
    for seed in range(6):  # the old code left joint 7 0.09-0.25 rad from its limit for seeds 1, 2, 4, 5
        solutions = cs.model.side_grasp_ik(T_tcp, n=2, rng=seed)
        found += len(solutions)
        for q in solutions:
            assert robot.on_side_grasp_branch(q)
            assert np.abs(robot.fk(q) - cs.model.to_base(T_tcp)).max() < 1e-5  # the same pose
            room = joint7_room(robot, q)
            assert room >= 0.35, f"seed {seed}: joint 7 at {q[6]:.2f} rad, {room:.2f} from its limit"
    assert found >= 6, "the diagnosed placement must stay reachable"


def test_free_joint_keeps_the_pose_and_gains_room(mirrored7):
    cs, lab, robot, _ = mirrored7
    T = cs.model.to_base(salt_grasp_on_balance(cs, lab))
    # a configuration holding that pose with joint 7 near its limit (the old choice)
    near = [q for q in robot.ik(T, "tcp", q_seed=robot.side_grasp_seed(T), n_solutions=12, rng=1, timeout=1.0)]
    near = [q for q in near if robot.on_side_grasp_branch(q) and joint7_room(robot, q) < 0.2]
    assert near, "the self-motion must reach joint 7's limit here (the premise)"
    q0 = near[0]
    q = free_joint(robot, q0, T, 6, 0.8)
    assert np.abs(robot.fk(q) - T).max() < 1e-5
    assert robot.within_limits(q)
    assert joint7_room(robot, q) > joint7_room(robot, q0) + 0.2
    # other joints keep their room (or at least 0.8 rad of it)
    others = [j for j in range(7) if j != 6]
    assert min(min(q[j] - robot.lower[j], robot.upper[j] - q[j]) for j in others) >= min(
        min(min(q0[j] - robot.lower[j], robot.upper[j] - q0[j]) for j in others), 0.8
    )
    # a configuration with the room already is left as it is
    assert np.array_equal(free_joint(robot, q, T, 6, joint7_room(robot, q) - 0.05), q)


def test_panda7_plans_the_mirrored_bench_as_cheaply_as_the_paper_bench():
    """The carry to the balance no longer needs extra motions: the same FD calls and motions as
    on the paper's bench (was 7 FD calls, 10 motions, 4.9 s of effort)."""
    lab = load_lab(tree_file("labs/mirrored_lab.yaml"))
    plan = plan_experiment(parse_file(tree_file("solubility_nacl.xdl")), lab, "panda7", seed=0)
    assert plan.stats["motion_plans"] <= 6
    assert plan.stats["fd_calls"] <= 6
    assert plan.stats["planning_effort_s"] < 2.5
