"""Kinematics: FK agrees with pybullet, Jacobians with finite differences, IK reaches what FK makes."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from chembt.collision import CollisionWorld
from chembt.collision.reference import PybulletReference
from chembt.robots import T_tcp_grasped, load_robot
from chembt.robots.ik import DISTINCT_RAD, IKProblem


@pytest.fixture(scope="module", params=["panda7", "panda8"])
def robot(request):
    return load_robot(request.param)


def _rotation_angle(Ra, Rb) -> float:
    return float(np.linalg.norm(pin.log3(Ra.T @ Rb)))


def test_fk_agrees_with_pybullet(robot):
    reference = PybulletReference(CollisionWorld(robot))
    try:
        rng = np.random.default_rng(11)
        worst_position = worst_rotation = 0.0
        for _ in range(150):
            q = robot.random_configuration(rng)
            reference.set_configuration(q)
            for frame in ("tcp", "flange", "panda_hand", "panda_link4", "panda_leftfinger"):
                ours, theirs = robot.fk(q, frame), reference.link_pose(frame)
                worst_position = max(worst_position, np.linalg.norm(ours[:3, 3] - theirs[:3, 3]))
                worst_rotation = max(worst_rotation, _rotation_angle(ours[:3, :3], theirs[:3, :3]))
        assert worst_position < 1e-6
        assert worst_rotation < 1e-6
    finally:
        reference.close()


@pytest.mark.parametrize("with_tool", [False, True])
def test_jacobian_matches_finite_differences(robot, with_tool):
    tool = (
        T_tcp_grasped(0.03) @ np.array([[1, 0, 0, 0.01], [0, 1, 0, 0.02], [0, 0, 1, -0.04], [0, 0, 0, 1.0]])
        if with_tool
        else None
    )
    rng = np.random.default_rng(2)
    h = 1e-7
    for _ in range(10):
        q = robot.random_configuration(rng)
        J = robot.jacobian(q, "tcp", tool)
        assert J.shape == (6, robot.dof)
        T0 = robot.fk(q, "tcp", tool)
        for i in range(robot.dof):
            dq = np.zeros(robot.dof)
            dq[i] = h
            T1 = robot.fk(q + dq, "tcp", tool)
            linear = (T1[:3, 3] - T0[:3, 3]) / h
            angular = pin.log3(T1[:3, :3] @ T0[:3, :3].T) / h  # world-aligned angular velocity
            np.testing.assert_allclose(J[:3, i], linear, atol=1e-5)
            np.testing.assert_allclose(J[3:, i], angular, atol=1e-5)


def test_ik_reaches_random_reachable_targets(robot):
    """>= 99.5 % of targets made by FK of random configurations; every solution within limits."""
    rng = np.random.default_rng(20)
    trials, reached = 200, 0
    for _ in range(trials):
        target = robot.fk(robot.random_configuration(rng))
        solutions = robot.ik(target, rng=rng, timeout=1.0, max_restarts=300)
        for q in solutions:
            assert robot.within_limits(q)
        if solutions:
            T = robot.fk(solutions[0])
            assert np.linalg.norm(T[:3, 3] - target[:3, 3]) < 1e-5
            assert _rotation_angle(T[:3, :3], target[:3, :3]) < 1e-5
            reached += 1
    assert reached / trials >= 0.995


def test_ik_returns_distinct_solutions(robot):
    rng = np.random.default_rng(4)
    target = robot.fk(robot.home)
    solutions = robot.ik(target, n_solutions=4, rng=rng, timeout=2.0)
    assert len(solutions) == 4
    for i, a in enumerate(solutions):
        assert robot.within_limits(a)
        np.testing.assert_allclose(robot.fk(a), target, atol=1e-5)
        for b in solutions[i + 1 :]:
            assert np.linalg.norm(a - b) > DISTINCT_RAD


def test_ik_from_a_seed_that_solves_returns_the_seed_first(robot):
    q = robot.random_configuration(np.random.default_rng(8))
    solutions = robot.ik(robot.fk(q), q_seed=q, n_solutions=3, rng=1, timeout=1.0)
    np.testing.assert_allclose(solutions[0], q, atol=1e-9)
    distances = [np.linalg.norm(s - q) for s in solutions]
    assert distances == sorted(distances)


def test_manipulability_objective_climbs_in_the_null_space(robot):
    rng = np.random.default_rng(9)
    for _ in range(5):
        target = robot.fk(robot.random_configuration(rng))
        problem = IKProblem(robot, target, "tcp", None, None)
        start = robot.ik(target, rng=rng, timeout=1.0)[0]
        better, w = problem.raise_manipulability(start)
        assert w >= robot.manipulability(start) - 1e-12
        assert w == pytest.approx(robot.manipulability(better))
        np.testing.assert_allclose(robot.fk(better), target, atol=1e-5)
        assert robot.within_limits(better)
    solutions = robot.ik(target, objective="manipulability", n_solutions=3, rng=rng, timeout=2.0)
    scores = [robot.manipulability(q) for q in solutions]
    assert solutions and scores == sorted(scores, reverse=True)


def test_upright_targets_leave_the_yaw_free(robot):
    """Position and vessel axis vertical; the solver may pick any yaw."""
    rng = np.random.default_rng(12)
    tool = T_tcp_grasped(0.035)
    found = 0
    for _ in range(40):
        x, y, z = rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(0.15, 0.4)
        target = np.eye(4)
        target[:3, 3] = [x, y, z]
        # a deliberately odd yaw in the target rotation: it must not matter
        target[:3, :3] = pin.exp3(np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)]))
        solutions = robot.ik(target, "tcp", tool=tool, upright_tolerance=0.1, rng=rng, timeout=1.0)
        if not solutions:
            continue
        found += 1
        q = solutions[0]
        assert robot.within_limits(q)
        T = robot.fk(q, "tcp", tool)
        assert np.linalg.norm(T[:3, 3] - target[:3, 3]) < 1e-5
        assert robot.tilt(q, "tcp", tool) <= 0.1
    assert found >= 38


def test_unreachable_targets_give_no_solution_quickly(robot):
    target = np.eye(4)
    target[:3, 3] = [3.0, 0.0, 0.5]
    assert robot.ik(target, rng=0, timeout=0.02) == []


def test_bad_ik_arguments_are_refused(robot):
    with pytest.raises(ValueError, match="4x4"):
        robot.ik(np.eye(3))
    with pytest.raises(ValueError, match="objective"):
        robot.ik(np.eye(4), objective="fastest")
    with pytest.raises(ValueError, match="n_solutions"):
        robot.ik(np.eye(4), n_solutions=0)
    with pytest.raises(ValueError, match="NaN"):
        robot.ik(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="not a rotation matrix"):
        robot.ik(np.diag([1.0, 1.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match=f"{robot.dof} joints"):
        robot.ik(robot.fk(robot.home), q_seed=[0.0, 0.0])


def test_upright_transport_goals_with_manipulability():
    """The planner's transport goals: vessel upright within 0.1 rad, yaw free, best manipulability first."""
    robot = load_robot("panda8")
    tool = T_tcp_grasped(0.035)
    target = np.eye(4)
    target[:3, 3] = [0.5, 0.15, 0.3]
    solutions = robot.ik(
        target, "tcp", tool=tool, upright_tolerance=0.1, objective="manipulability", n_solutions=3, rng=3, timeout=2.0
    )
    assert len(solutions) == 3
    scores = [robot.manipulability(q, "tcp", tool) for q in solutions]
    assert scores == sorted(scores, reverse=True)
    for q in solutions:
        assert robot.within_limits(q) and robot.tilt(q, "tcp", tool) <= 0.1
        np.testing.assert_allclose(robot.fk(q, "tcp", tool)[:3, 3], target[:3, 3], atol=1e-5)


def test_bench_kinematics_prints_a_table_and_writes_the_agreed_json(tmp_path, capsys):
    path = Path(__file__).resolve().parent.parent / "tools" / "bench_kinematics.py"
    spec = importlib.util.spec_from_file_location("bench_kinematics", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "kinematics.json"
    assert bench.main(["--robots", "panda8", "--trials", "10", "--json", str(out)]) == 0
    assert "panda8" in capsys.readouterr().out
    figures = json.loads(out.read_text())
    assert list(figures) == ["panda8"]
    for key in ("ik_success", "ik_median_ms", "fk_jacobian_us", "collision_check_us"):
        assert isinstance(figures["panda8"][key], float)
    assert 0.0 <= figures["panda8"]["ik_success"] <= 1.0


def test_manipulability_gradient_is_exact(robot):
    rng = np.random.default_rng(13)
    tool = T_tcp_grasped(0.03)
    for _ in range(5):
        q = robot.random_configuration(rng)
        w, grad = IKProblem.manipulability_gradient(robot.jacobian(q, "tcp", tool))
        assert w == pytest.approx(robot.manipulability(q, "tcp", tool))
        h = 1e-6
        numeric = [(robot.manipulability(q + h * np.eye(robot.dof)[i], "tcp", tool) - w) / h for i in range(robot.dof)]
        np.testing.assert_allclose(grad, numeric, atol=1e-6 + 1e-4 * np.abs(numeric).max())
