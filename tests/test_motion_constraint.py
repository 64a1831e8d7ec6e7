"""The upright constraint: its analytic Jacobian against finite differences, and projection."""

import numpy as np
import pytest

from chembt.motion.constraint import VESSEL_AXIS_IN_TCP, UprightAxis, UprightConstraint
from chembt.robots import T_tcp_grasped, load_robot


@pytest.mark.parametrize("name", ["panda7", "panda8"])
def test_jacobian_matches_finite_differences(name):
    robot = load_robot(name)
    upright = UprightAxis(robot)
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(20):
        q = robot.random_configuration(rng)
        J = upright.jacobian(q)
        numeric = np.empty_like(J)
        for i in range(len(q)):
            dq = np.zeros(len(q))
            dq[i] = h
            numeric[:, i] = (upright.function(q + dq) - upright.function(q - dq)) / (2 * h)
        assert np.allclose(J, numeric, atol=1e-7), np.abs(J - numeric).max()


def test_axis_is_the_grasped_frames_z_axis():
    """The constraint's vessel axis is the z axis of the side grasp's grasped frame."""
    robot = load_robot("panda8")
    upright = UprightAxis(robot)
    q = robot.random_configuration(1)
    grasped = robot.fk(q, "tcp", tool=T_tcp_grasped(0.035))
    assert np.allclose(upright.axis_in_world(q), grasped[:3, 2])
    assert upright.tilt(q) == pytest.approx(robot.tilt(q, "tcp", tool=T_tcp_grasped(0.035)), abs=1e-9)
    assert np.allclose(VESSEL_AXIS_IN_TCP, [1.0, 0.0, 0.0])


def test_projection_reaches_the_band():
    robot = load_robot("panda8")
    upright = UprightAxis(robot)
    constraint = UprightConstraint(upright, robot.dof, band_rad=0.05)
    rng = np.random.default_rng(2)
    reached = 0
    for _ in range(20):
        q = robot.random_configuration(rng)
        if upright.axis_in_world(q)[2] < 0.5:
            continue  # far below the horizon Newton may find the upside-down solution
        p = constraint.project_config(q)
        if p is not None:
            reached += 1
            assert upright.tilt(p) <= 0.05 + 1e-9
    assert reached >= 1
    # OMPL's own callbacks give the same numbers
    q = robot.home
    out = np.zeros(2)
    constraint.function(q, out)
    assert np.allclose(out, upright.function(q))
    jac = np.zeros((2, robot.dof))
    constraint.jacobian(q, jac)
    assert np.allclose(jac, upright.jacobian(q))
