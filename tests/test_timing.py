"""Ruckig path timing: limits hold at the control rate and the path is followed exactly."""

import numpy as np
import pytest

from chembt.motion.checks import check_trajectory, trajectory_derivatives
from chembt.motion.timing import (
    CONTROL_DT,
    FREE_SCALE,
    LIQUID_SCALE,
    LimitScale,
    TimingError,
    deduplicate,
    densify,
    time_path,
)
from chembt.motion.trajectory import Trajectory
from chembt.robots import load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda7")


def corner_path(robot, seed=0, corners=3, step=0.01):
    """A piecewise-straight joint path with sharp corners, densely interpolated."""
    rng = np.random.default_rng(seed)
    mid = 0.5 * (robot.lower + robot.upper)
    span = 0.25 * (robot.upper - robot.lower)
    way = mid + rng.uniform(-1, 1, (corners + 1, robot.dof)) * span
    return densify(way, step)


def distance_to_polyline(points, polyline):
    """Largest distance of each point to the nearest segment of the polyline."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    worst = 0.0
    for p in points:
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18), 0, 1)
        worst = max(worst, float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1))))
    return worst


@pytest.mark.parametrize("scale", [FREE_SCALE, LIQUID_SCALE])
def test_limits_hold_at_the_control_rate(robot, scale):
    traj = time_path(robot, corner_path(robot), scale)
    assert traj.dt == CONTROL_DT
    vel, acc, jerk = trajectory_derivatives(traj)
    assert np.all(np.abs(vel) <= robot.velocity_limits * scale.velocity * 1.02)
    assert np.all(np.abs(acc) <= robot.acceleration_limits * scale.acceleration * 1.02)
    assert np.all(np.abs(jerk) <= robot.jerk_limits * scale.jerk * 1.02)
    assert check_trajectory(robot, None, traj, constrained=False) == []
    # the speed actually uses the budget somewhere (it is not timid)
    assert np.max(np.abs(vel) / (robot.velocity_limits * scale.velocity)) > 0.5


def test_follows_the_path_and_ends_at_rest(robot):
    path = corner_path(robot, seed=1)
    traj = time_path(robot, path, FREE_SCALE)
    assert np.allclose(traj.positions[0], path[0]) and np.allclose(traj.positions[-1], path[-1])
    assert np.allclose(traj.velocities[0], 0, atol=1e-9) and np.allclose(traj.velocities[-1], 0, atol=1e-9)
    # between the dense states the spline stays within a fraction of their spacing (0.01 rad)
    # of the planned straight segments, except where it rounds a corner
    assert distance_to_polyline(traj.positions[::10], path) < 5e-3


def test_sections_make_corners_cheap(robot):
    """One sharp corner must not slow the whole move to the corner's speed."""
    path = corner_path(robot, seed=2)
    traj = time_path(robot, path, FREE_SCALE)
    length = np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))
    assert traj.meta["sections"] > 1
    # at least a third of the fastest speed the joints' velocity limits allow on average
    assert length / traj.duration > 0.33 * np.min(robot.velocity_limits * FREE_SCALE.velocity) / np.sqrt(robot.dof)


def test_liquid_is_slower_than_free(robot):
    path = corner_path(robot, seed=3)
    assert time_path(robot, path, LIQUID_SCALE).duration > time_path(robot, path, FREE_SCALE).duration
    assert time_path(robot, path, carrying_liquid=True).meta["limit_scale"] == [0.25, 0.05, 0.05]


def test_duplicates_and_degenerate_paths(robot):
    q = robot.home
    path = np.array([q, q, q + 0.1, q + 0.1, q + 0.2])
    assert len(deduplicate(path)) == 3
    still = time_path(robot, [q, q])
    assert len(still) == 1 and still.duration == 0.0
    two = time_path(robot, [q, q + 0.3])
    assert np.allclose(two.positions[-1], q + 0.3)
    with pytest.raises(TimingError):
        time_path(robot, np.zeros((0, robot.dof)))
    with pytest.raises(ValueError):
        LimitScale(0.0, 0.5, 0.5)


def test_check_trajectory_finds_violations(robot):
    traj = time_path(robot, corner_path(robot, seed=4), FREE_SCALE)
    bad = traj.positions.copy()
    bad[len(bad) // 2] += 0.01  # a 10 mrad jump in one control period
    found = check_trajectory(robot, None, Trajectory(traj.joint_names, traj.dt, bad, meta=traj.meta), constrained=False)
    kinds = {v.kind for v in found}
    assert {"velocity_limit", "acceleration_limit", "jerk_limit"} <= kinds
    assert all(v.time_s is not None and str(v) for v in found)
    beyond = traj.positions.copy()
    beyond[-1, 3] = robot.upper[3] + 0.01
    found = check_trajectory(
        robot, None, Trajectory(traj.joint_names, traj.dt, beyond, meta=traj.meta), constrained=False
    )
    assert found[0].kind == "position_limit" and found[0].index == len(beyond) - 1
    other = Trajectory([f"j{i}" for i in range(robot.dof)], traj.dt, traj.positions)
    assert check_trajectory(robot, None, other, constrained=False)[0].kind == "joint_names"
