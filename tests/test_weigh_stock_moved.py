"""A stock set on the balance and picked up again: the belief of where it stands follows the hand.

The solid's beaker is weighed by difference, so the robot grasps a vessel it set down
itself: the next look before that grasp must aim where it was put (turned as the hand
turned it, for its tag), not where the look-around first saw it.
"""

from __future__ import annotations

import numpy as np
import pytest

from chembt.bt.belief import SceneBelief
from chembt.bt.skill import SkillContext
from chembt.perception.service import Perception
from chembt.resources import tree_file
from chembt.robots import load_robot
from chembt.world.layout import load_lab, pose_matrix
from skills.pick import placed_pose, remember_hold


@pytest.fixture(scope="module")
def context():
    return SkillContext(robot=load_robot("panda8"), lab=load_lab(tree_file("labs/paper_lab.yaml")))


def yaw_of(T) -> float:
    return float(np.arctan2(T[1, 0], T[0, 0]))


def test_the_placed_vessel_is_turned_as_the_hand_turned_it(context):
    robot = context.robot
    q_pick = robot.home.copy()
    seen = pose_matrix((0.62, -0.02, 0.0), 0.4)  # the look saw its tag turned by 0.4 rad
    belief = SceneBelief.from_lab(context.lab)
    belief.believe("nacl_beaker", seen, 1.0, "perception")
    remember_hold(context, belief, "nacl_beaker", q_pick, planned_pose=pose_matrix((0.62, -0.02, 0.0), 0.0))
    assert belief.holding("nacl_beaker") is not None and belief.held.source == "grasp"
    q_place = q_pick.copy()
    q_place[0] += 0.3  # the base joint turns the hand (and what it holds) about the vertical
    spot = pose_matrix((0.60, 0.24, 0.08), 0.0)  # the planner's spot on the balance (a cylinder: no yaw)
    pose = placed_pose(context, belief, "nacl_beaker", q_place, spot)
    assert np.allclose(pose[:3, 3], spot[:3, 3])
    assert yaw_of(pose) == pytest.approx(0.4 + 0.3, abs=1e-6)
    assert np.allclose(pose[:3, 2], [0.0, 0.0, 1.0])
    assert belief.held is None  # used once, for this placing


def test_without_a_remembered_hold_the_planned_spot_is_believed(context):
    belief = SceneBelief.from_lab(context.lab)
    spot = pose_matrix((0.60, 0.24, 0.08), 0.0)
    assert np.allclose(placed_pose(context, belief, "nacl_beaker", context.robot.home, spot), spot)
    assert placed_pose(context, belief, "nacl_beaker", context.robot.home, None) is None


def test_the_next_close_look_aims_where_the_vessel_was_put(context):
    perception = Perception(None, context.robot, None, context.lab)
    spot = pose_matrix((0.60, 0.24, 0.08), 0.2)

    def aimed_at(look) -> float:
        T = look.views[0][1]  # the camera's optical axis (z) passes close to the vessel
        target = spot[:3, 3] + np.array([0.0, 0.0, 0.035])
        along = T[:3, 2] @ (target - T[:3, 3])
        return float(np.linalg.norm(T[:3, 3] + along * T[:3, 2] - target))

    before = perception.look(["nacl_beaker"], close=True)  # nothing seen yet: the layout's table pose
    assert aimed_at(before) > 0.1
    perception.moved("nacl_beaker", spot)
    assert aimed_at(perception.look(["nacl_beaker"], close=True)) < 0.05
