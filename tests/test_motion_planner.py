"""MotionPlanner: upright and free queries, every failure reason, roadmap reuse, the bench tool."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

import chembt.motion.planner as planner_module
from chembt.collision import CollisionWorld
from chembt.motion import MotionPlanner, Reason, TimingError, Violation, check_trajectory, max_tilt
from chembt.robots import load_robot, side_grasp

ROOT = Path(__file__).resolve().parent.parent
BEAKER_R, BEAKER_H, GRASP_H = 0.035, 0.095, 0.045


def pose(p):
    T = np.eye(4)
    T[:3, 3] = p
    return T


@pytest.fixture(scope="module")
def scene():
    """panda8 over a table (top at z = 0) holding a beaker in a side grasp."""
    robot = load_robot("panda8")
    world = CollisionWorld(robot)
    world.add_box("table", pose([0.35, 0.0, -0.02]), (1.4, 1.4, 0.04))
    grasp = side_grasp(BEAKER_R, GRASP_H)
    centre = grasp.T_grasped_bottom.copy()
    centre[2, 3] += BEAKER_H / 2
    world.attach("beaker", centre, ("cylinder", (BEAKER_R, BEAKER_H)), T_tcp_grasped=grasp.T_tcp_grasped)
    return robot, world, grasp


def upright_config(robot, grasp, position, seed, near=None):
    sols = robot.ik(
        pose(position),
        "tcp",
        n_solutions=1,
        objective="manipulability" if near is None else "pose",
        upright_tolerance=0.05,
        tool=grasp.T_tcp_grasped,
        rng=seed,
        q_seed=near,
    )
    assert sols, f"no IK at {position}"
    return sols[0]


def test_upright_transport_between_positions(scene):
    robot, world, grasp = scene
    planner = MotionPlanner(robot, world, rng=0)
    q0 = upright_config(robot, grasp, [0.45, -0.25, 0.25], 1)
    result = planner.plan_to_pose(q0, [0.50, 0.25, 0.30], frame="grasped", tolerance=0.1, time_budget=3.0)
    assert result.ok, result.message
    assert result.reason is Reason.OK
    traj = result.trajectory
    assert np.allclose(traj.positions[0], q0)
    reached = robot.fk(traj.positions[-1], "tcp", tool=grasp.T_tcp_grasped)[:3, 3]
    assert np.linalg.norm(reached - [0.50, 0.25, 0.30]) < 2e-3
    assert check_trajectory(robot, world, traj, constrained=True, tolerance=0.1) == []
    assert max_tilt(robot, traj) <= 0.1
    assert traj.meta["limit_scale"] == [0.25, 0.05, 0.05]  # carrying liquid by default when constrained
    assert traj.meta["link"] == "tcp" and traj.meta["upright_axis_in_link"] == [1.0, 0.0, 0.0]
    assert result.stats["planner"] in ("projected-line", "rrtconnect") and result.stats["ik_candidates"] >= 1


def test_free_motion_to_configurations(scene):
    robot, world, grasp = scene
    planner = MotionPlanner(robot, world, rng=1)
    q0 = upright_config(robot, grasp, [0.45, 0.0, 0.30], 2)
    for joint in (5, 4, 3):  # a wrist joint whose turn tilts the vessel here (not one about its axis)
        goal = q0.copy()
        goal[0] += 0.8
        goal[joint] -= 0.4  # tilts the vessel: fine for an unconstrained move
        if max_tilt(robot, np.array([goal])) > 0.2:
            break
    assert max_tilt(robot, np.array([goal])) > 0.2
    result = planner.plan_to_config(q0, [goal], constrained=False, time_budget=2.0)
    assert result.ok, result.message
    assert np.allclose(result.trajectory.positions[-1], goal)
    assert result.trajectory.meta["limit_scale"] == [0.5, 0.25, 0.25]
    # the same goal is refused as an upright move: the goal tilts the vessel
    refused = planner.plan_to_config(q0, [goal], constrained=True, tolerance=0.1)
    assert refused.reason is Reason.GOAL_VIOLATES_CONSTRAINT and "tilted" in refused.message


def test_failure_reasons(scene):
    robot, world, grasp = scene
    planner = MotionPlanner(robot, world, rng=2)
    q0 = upright_config(robot, grasp, [0.45, 0.1, 0.25], 3)
    rng = np.random.default_rng(0)
    down = next(
        q for q in (robot.random_configuration(rng) for _ in range(200)) if robot.fk(q, "tcp")[2, 3] < -0.05
    )  # the hand under the table top
    assert world.in_collision(down)
    assert planner.plan_to_config(down, [q0]).reason is Reason.START_IN_COLLISION
    assert planner.plan_to_config(q0, [down]).reason is Reason.GOAL_IN_COLLISION
    # a start within the joint limits whose vessel tilts past the tolerance: turn one wrist or elbow joint by
    # 0.5 rad (which one depends on q0, whose IK is time-limited: under load joint 4 can end at its limit)
    turns = [q0 + d * np.eye(robot.dof)[j] for j in (5, 3, 1) for d in (-0.5, 0.5)]
    tilted = next(q for q in turns if robot.tilt(q, "tcp", tool=grasp.T_tcp_grasped) > 0.1 and robot.within_limits(q))
    assert planner.plan_to_config(tilted, [q0], constrained=True).reason is Reason.START_VIOLATES_CONSTRAINT
    beyond = q0.copy()
    beyond[3] = robot.upper[3] + 0.2
    assert planner.plan_to_config(beyond, [q0]).reason is Reason.START_OUT_OF_LIMITS
    assert planner.plan_to_config(q0, [beyond]).reason is Reason.GOAL_OUT_OF_LIMITS
    assert planner.plan_to_config(q0, np.zeros((0, robot.dof))).reason is Reason.INVALID_INPUT
    assert planner.plan_to_config(q0[:3], [q0]).reason is Reason.INVALID_INPUT
    far = planner.plan_to_pose(q0, [2.0, 0.0, 0.3], frame="grasped", time_budget=0.5, attempts=1)
    assert far.reason is Reason.NO_IK and not far.ok and "no IK" in far.message
    goal = upright_config(robot, grasp, [0.5, -0.3, 0.3], 4)
    hurried = planner.plan_to_config(q0, [goal], constrained=True, time_budget=1e-6)
    assert hurried.reason is Reason.NO_PATH and "found no upright path" in hurried.message


def test_prm_roadmap_is_reused_until_the_scene_changes(scene):
    robot, world, grasp = scene
    planner = MotionPlanner(robot, world, rng=3)
    # short moves between nearby IK solutions, so that a young roadmap answers them quickly
    q0 = upright_config(robot, grasp, [0.45, -0.05, 0.25], 5)
    q1 = upright_config(robot, grasp, [0.50, 0.0, 0.28], 6, near=q0)
    q2 = upright_config(robot, grasp, [0.45, 0.05, 0.25], 7, near=q1)
    first = planner.plan_to_config(q0, [q1], constrained=True, planner="prmstar", time_budget=3.0)
    assert first.ok, first.message
    assert first.stats["roadmap_milestones_before"] == 0
    # "auto" now picks PRM* because this scene has a roadmap, and starts from its graph
    second = planner.plan_to_config(q1, [q2], constrained=True, time_budget=3.0)
    assert second.ok, second.message
    assert second.stats["planner"] == "prmstar"
    assert second.stats["roadmap_milestones_before"] >= first.stats["roadmap_milestones_after"] > 0
    planner.scene_changed()
    third = planner.plan_to_config(q2, [q0], constrained=True, time_budget=3.0)
    assert third.stats["planner"] in ("projected-line", "rrtconnect")  # no roadmap to reuse any more


def test_bench_tool_json_and_dump(tmp_path):
    out = tmp_path / "bench.json"
    dump = tmp_path / "dump"
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "bench_constrained.py"),
            "--robot",
            "panda8",
            "--scenario",
            "1",
            "--trials",
            "2",
            "--seed",
            "0",
            "--json",
            str(out),
            "--dump",
            str(dump),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "plan success" in proc.stdout
    figures = json.loads(out.read_text())
    for key in (
        "robot",
        "scenario",
        "trials",
        "ik_success",
        "plan_success",
        "median_plan_time_s",
        "p95_plan_time_s",
        "max_tilt_rad",
    ):
        assert key in figures
    assert figures["robot"] == "panda8" and figures["trials"] == 2
    files = sorted(dump.glob("*.json"))
    assert len(files) == round(2 * figures["plan_success"])
    if files:
        data = json.loads(files[0].read_text())
        assert set(data) >= {
            "robot",
            "urdf",
            "joint_names",
            "dt",
            "positions",
            "link",
            "upright_axis_in_link",
            "tolerance_rad",
        }
        assert Path(data["urdf"]).is_absolute() and Path(data["urdf"]).is_file()
        assert len(data["positions"][0]) == len(data["joint_names"]) == 8
        assert recheck_tilt_with_pybullet(data) <= data["tolerance_rad"]


def recheck_tilt_with_pybullet(data, stride=50):
    """The largest tilt of a dumped trajectory by pybullet's kinematics (not pinocchio's)."""
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(data["urdf"], useFixedBase=True, physicsClientId=client)
        joints, link = {}, None
        for i in range(pb.getNumJoints(body, physicsClientId=client)):
            info = pb.getJointInfo(body, i, physicsClientId=client)
            joints[info[1].decode()] = i
            if info[12].decode() == data["link"]:
                link = i
        assert link is not None, f"no link {data['link']} in {data['urdf']}"
        axis = np.asarray(data["upright_axis_in_link"])
        worst = 0.0
        positions = data["positions"]
        for q in positions[::stride] + [positions[-1]]:
            for name, value in zip(data["joint_names"], q):
                pb.resetJointState(body, joints[name], value, physicsClientId=client)
            orientation = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)[5]
            up = np.asarray(pb.getMatrixFromQuaternion(orientation)).reshape(3, 3) @ axis
            worst = max(worst, float(np.arccos(np.clip(up[2], -1.0, 1.0))))
        return worst
    finally:
        pb.disconnect(client)


def test_timing_and_trajectory_failures_are_answers(scene, monkeypatch):
    """A path that cannot be timed, or a timed trajectory that fails its check, is reported
    with its reason, and the planned path is still handed back for diagnosis."""
    robot, world, grasp = scene
    planner = MotionPlanner(robot, world, rng=4)
    q0 = upright_config(robot, grasp, [0.45, -0.1, 0.25], 8)
    q1 = upright_config(robot, grasp, [0.50, 0.05, 0.28], 9, near=q0)

    def untimeable(*args, **kwargs):
        raise TimingError("Ruckig: ErrorInvalidInput")

    monkeypatch.setattr(planner_module, "time_path", untimeable)
    result = planner.plan_to_config(q0, [q1], constrained=True)
    assert result.reason is Reason.TIMING_INFEASIBLE and "ErrorInvalidInput" in result.message
    assert result.path is not None and result.trajectory is None
    monkeypatch.undo()

    def one_violation(*args, **kwargs):
        return [Violation("collision", 7, 0.007, 1.0, 0.0, "arm or carried vessel in collision")]

    monkeypatch.setattr(planner_module, "check_trajectory", one_violation)
    result = planner.plan_to_config(q0, [q1], constrained=True)
    assert result.reason is Reason.TRAJECTORY_INVALID and "t=0.007 s" in result.message
    assert result.trajectory is not None and not result.ok
