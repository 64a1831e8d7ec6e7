"""The projected straight line, and the raised carry (lift, across, lower), tried before OMPL on upright queries (panda7)."""

import numpy as np

from chembt.collision import CollisionWorld
from chembt.motion import MotionPlanner, check_trajectory
from chembt.robots import load_robot, side_grasp

# a carry the task planner asked for on solubility_nacl (seed 0): to a pour configuration
# with the wrist (joint 5) within 3 mrad of its limit; RRTConnect failed it in 0.5 + 1.5 s
START = [1.05, 1.57, -1.30, -2.44, -2.80, 2.21, -1.00]
GOAL = [1.49, 1.70, -1.26, -2.23, -2.897, 1.29, -0.95]


def _scene(radius=0.035, height=0.095, grasp_height=0.045):
    """panda7 holding a beaker in a side grasp, in an empty world."""
    robot = load_robot("panda7")
    world = CollisionWorld(robot)
    grasp = side_grasp(radius, grasp_height)
    centre = grasp.T_grasped_bottom.copy()
    centre[2, 3] += height / 2
    world.attach("beaker", centre, ("cylinder", (radius, height)), T_tcp_grasped=grasp.T_tcp_grasped)
    return robot, world


def _upright(planner, q):
    return planner._space(True, 0.1).constraint.project_config(np.asarray(q, dtype=float))


def test_pinned_carry_is_the_projected_line():
    robot, world = _scene()
    planner = MotionPlanner(robot, world, rng=0)
    q0, q1 = _upright(planner, START), _upright(planner, GOAL)
    assert q0 is not None and q1 is not None and robot.within_limits(q1)
    result = planner.plan_to_config(q0, q1, constrained=True, tolerance=0.1, time_budget=1.0)
    assert result.ok, result.message
    assert result.stats["planner"] == "projected-line"
    assert check_trajectory(robot, world, result.trajectory, True, 0.1) == []
    assert np.allclose(result.trajectory.positions[-1], q1, atol=1e-6)


def test_line_refused_through_an_obstacle_falls_back_to_ompl():
    robot, world = _scene()
    planner = MotionPlanner(robot, world, rng=0)
    q0, q1 = _upright(planner, START), _upright(planner, GOAL)
    space = planner._space(True, 0.1)
    line = planner._projected_line(space, q0, q1)
    assert line is not None
    # a box around the line's middle: the line is refused
    mid = robot.fk(line[len(line) // 2], "tcp")
    world.add_box("block", mid, (0.05, 0.05, 0.05))
    try:
        assert planner._projected_line(space, q0, q1) is None
        result = planner.plan_to_config(q0, q1, constrained=True, tolerance=0.1, time_budget=0.5)
        assert result.stats.get("planner") != "projected-line"
    finally:
        world.remove("block")


def test_line_first_off_leaves_it_to_ompl():
    robot, world = _scene()
    planner = MotionPlanner(robot, world, rng=0, line_first=False)
    q0, q1 = _upright(planner, START), _upright(planner, GOAL)
    result = planner.plan_to_config(q0, q1, constrained=True, tolerance=0.1, time_budget=0.3)
    assert result.stats.get("planner") == "rrtconnect" and "line_time_s" not in result.stats


# a carry the task planner asked for on solubility_alum (seed 0): the alum beaker lifted off
# the table beside the hotplate, to its pour over the dish on the hotplate; the line runs
# through the hotplate and RRTConnect failed it in 5 s
ALUM_LIFTED = [0.36, 1.469, -0.962, -2.517, -2.693, 1.551, -1.213]
ALUM_POUR = [1.102, 1.471, -1.308, -2.428, -2.789, 2.278, -1.113]


def test_a_carry_over_the_hotplate_lifts_first():
    robot, world = _scene(radius=0.026, height=0.07, grasp_height=0.049)  # the alum beaker
    hotplate = np.eye(4)
    hotplate[:3, 3] = (0.52, -0.28, 0.0525)
    world.add_box("hotplate", hotplate, (0.27, 0.16, 0.105))
    planner = MotionPlanner(robot, world, rng=0)
    q0, q1 = _upright(planner, ALUM_LIFTED), _upright(planner, ALUM_POUR)
    assert planner._projected_line(planner._space(True, 0.1), q0, q1) is None  # through the hotplate
    result = planner.plan_to_config(q0, q1, constrained=True, tolerance=0.1, time_budget=1.0)
    assert result.ok, result.message
    assert result.stats["planner"] == "raised-carry"
    traj = result.trajectory
    assert check_trajectory(robot, world, traj, True, 0.1) == []
    heights = [robot.fk(q, "tcp")[2, 3] for q in traj.positions]
    assert max(heights) >= robot.fk(q1, "tcp")[2, 3] - 0.01  # the beaker went up to the pour's height ...
    assert np.allclose(traj.positions[-1], q1, atol=1e-6)  # ... and ended at the pour
