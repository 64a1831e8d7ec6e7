"""Robot models: generated URDFs, limits from libfranka, panda8's servo mounting, grasp frames."""

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from lxml import etree
from scipy.spatial import ConvexHull  # the reference only: chembt itself does not import scipy (start-up time)

from chembt.collision.geometry import convex_hull
from chembt.errors import InputError
from chembt.robots import T_tcp_grasped, load_robot, side_grasp
from chembt.robots import urdf as robot_urdf

FACTS_LOWER = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
FACTS_UPPER = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
FACTS_VELOCITY = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
FACTS_ACCELERATION = [15, 7.5, 10, 12.5, 15, 20, 20]
FACTS_JERK = [7500, 3750, 5000, 6250, 7500, 10000, 10000]


@pytest.fixture(scope="module", params=["panda7", "panda8"])
def robot(request):
    return load_robot(request.param)


def test_unknown_robot_is_an_input_error():
    with pytest.raises(InputError, match="unknown robot 'ur5'.*panda7, panda8"):
        load_robot("ur5")


def test_load_robot_returns_one_object_per_name():
    assert load_robot("panda7") is load_robot("panda7")
    assert load_robot("panda7") is not load_robot("panda8")


def test_joint_names_and_limits_follow_libfranka(robot):
    n = 8 if robot.name == "panda8" else 7
    assert robot.dof == n and len(robot.joint_names) == n
    assert robot.joint_names[:7] == [f"panda_joint{i}" for i in range(1, 8)]
    assert robot.finger_joint_names == ["panda_finger_joint1", "panda_finger_joint2"]
    np.testing.assert_allclose(robot.lower[:7], FACTS_LOWER)
    np.testing.assert_allclose(robot.upper[:7], FACTS_UPPER)
    np.testing.assert_allclose(robot.velocity_limits[:7], FACTS_VELOCITY)
    np.testing.assert_allclose(robot.acceleration_limits[:7], FACTS_ACCELERATION)
    np.testing.assert_allclose(robot.jerk_limits[:7], FACTS_JERK)
    for limits in (robot.lower, robot.upper, robot.velocity_limits, robot.acceleration_limits, robot.jerk_limits):
        assert limits.shape == (n,)
    if robot.name == "panda8":
        servo = robot_urdf.SERVO
        assert robot.joint_names[7] == "servo_joint"
        assert (robot.lower[7], robot.upper[7]) == (servo.lower, servo.upper)
        # conservative: well inside the XM540-W150's 360 deg and 5.5 rad/s no-load speed
        assert -np.pi < robot.lower[7] < 0 < robot.upper[7] < np.pi
        assert 0 < robot.velocity_limits[7] < 5.5
    assert robot.within_limits(robot.home)


def test_generated_urdf_refers_to_pybullet_data_meshes_by_absolute_path(robot):
    path = Path(robot.urdf_path)
    assert path.is_absolute() and path.is_file()
    root = etree.parse(str(path)).getroot()
    meshes = [m.get("filename") for m in root.iter("mesh")]
    assert meshes
    source_dir = robot_urdf.source_urdf().parent.resolve()
    for mesh in meshes:
        assert Path(mesh).is_absolute() and Path(mesh).is_file()
        assert Path(mesh).resolve().is_relative_to(source_dir)
    # the URDF's limits are the robot's (one source of truth for pinocchio and pybullet)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for i, name in enumerate(robot.joint_names):
        limit = joints[name].find("limit")
        assert float(limit.get("lower")) == pytest.approx(robot.lower[i])
        assert float(limit.get("upper")) == pytest.approx(robot.upper[i])
        assert float(limit.get("velocity")) == pytest.approx(robot.velocity_limits[i])


def test_pybullet_loads_the_same_urdf_with_the_same_joints(robot):
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(robot.urdf_path), useFixedBase=True, physicsClientId=client)
        infos = [
            p.getJointInfo(body, j, physicsClientId=client) for j in range(p.getNumJoints(body, physicsClientId=client))
        ]
        movable = {i[1].decode(): (i[8], i[9]) for i in infos if i[2] != p.JOINT_FIXED}
        assert set(movable) == set(robot.joint_names) | set(robot.finger_joint_names)
        for k, name in enumerate(robot.joint_names):
            assert movable[name] == pytest.approx((robot.lower[k], robot.upper[k]))
        links = {i[12].decode() for i in infos}
        assert {"flange", "tcp", "panda_hand"} <= links
    finally:
        p.disconnect(client)


def test_home_is_flange_down(robot):
    flange = robot.fk(robot.home, "flange")
    assert flange[:3, 2] @ [0, 0, -1] > 0.999


def test_panda8_approaches_horizontally_with_the_flange_down():
    robot = load_robot("panda8")
    tcp = robot.fk(robot.home, "tcp")
    np.testing.assert_allclose(tcp[:3, 2], [1, 0, 0], atol=1e-5)  # approach along +x, flat
    np.testing.assert_allclose(tcp[:3, 0], [0, 0, 1], atol=1e-5)  # tcp x up: a side-grasped vessel is upright
    # the servo sits between the flange and the hand: the TCP is below and in front of the flange
    flange = robot.fk(robot.home, "flange")
    offset = flange[:3, :3].T @ (tcp[:3, 3] - flange[:3, 3])
    assert offset[2] == pytest.approx(robot_urdf.SERVO.axis_below_flange_m, abs=1e-9)
    assert np.hypot(offset[0], offset[1]) == pytest.approx(
        robot_urdf.SERVO.horn_to_hand_m + robot_urdf.TCP_OFFSET_M, abs=1e-9
    )


def test_panda8_servo_tilts_a_side_grasped_vessel_by_its_angle():
    robot = load_robot("panda8")
    tool = T_tcp_grasped(0.035)
    for angle in (-1.5, -0.3, 0.0, 0.7, 1.9):
        q = robot.home.copy()
        q[7] = angle
        assert robot.tilt(q, "tcp", tool) == pytest.approx(abs(angle), abs=1e-6)
        # rolling about the approach axis leaves the grasp point in place
        np.testing.assert_allclose(robot.fk(q, "tcp", tool)[:3, 3], robot.fk(robot.home, "tcp", tool)[:3, 3], atol=1e-9)


def test_side_grasp_frames():
    grasp = side_grasp(0.035, 0.05)
    R = grasp.T_tcp_grasped[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [1, 0, 0])  # vessel up = tcp x
    np.testing.assert_allclose(R[:, 0], [0, 0, 1])  # grasped x = the approach
    np.testing.assert_allclose(grasp.T_tcp_bottom[:3, 3], [-0.05, 0, 0])  # bottom below the grasp point
    assert grasp.finger_width_m == pytest.approx(0.07)
    with pytest.raises(ValueError, match="wider than the gripper"):
        side_grasp(0.05, 0.02)
    with pytest.raises(ValueError, match="positive"):
        T_tcp_grasped(0.0)
    with pytest.raises(ValueError, match="non-negative"):
        side_grasp(0.02, -0.01)


def test_bad_configurations_and_frames_are_refused(robot):
    with pytest.raises(ValueError, match=f"{robot.dof} joints"):
        robot.fk(np.zeros(3))
    with pytest.raises(ValueError, match="no frame 'gripper_tip'"):
        robot.fk(robot.home, "gripper_tip")
    with pytest.raises(ValueError, match="tool=chembt.robots.T_tcp_grasped"):
        robot.fk(robot.home, "grasped")


def test_random_configurations_are_within_limits(robot):
    rng = np.random.default_rng(3)
    qs = np.array([robot.random_configuration(rng) for _ in range(200)])
    assert np.all(qs >= robot.lower) and np.all(qs <= robot.upper)
    outside = robot.home.copy()
    outside[3] = 0.1  # joint 4 must stay below -0.0698
    assert robot.within_limits(outside) is False
    assert robot.within_limits(robot.home) is True


def test_fk_is_thread_safe(robot):
    rng = np.random.default_rng(5)
    qs = [robot.random_configuration(rng) for _ in range(300)]
    expected = [robot.fk(q) for q in qs]
    with ThreadPoolExecutor(2) as pool:  # two threads walking the list in opposite orders
        forward, backward = pool.map(lambda order: [robot.fk(qs[i]) for i in order], [range(300), range(299, -1, -1)])
    np.testing.assert_allclose(forward, expected, atol=1e-12)
    np.testing.assert_allclose(backward[::-1], expected, atol=1e-12)


def test_collision_hulls_are_qhulls_of_the_link_meshes():
    """The hull chembt builds without scipy (coal's qhull) is scipy's: the same vertices and triangles."""
    rng = np.random.default_rng(0)
    for n in (8, 100, 900):
        points = rng.normal(size=(n, 3))
        vertices, triangles = convex_hull(points)
        reference = ConvexHull(points)
        assert np.array_equal(vertices, reference.vertices)
        assert {tuple(sorted(t)) for t in triangles} == {tuple(sorted(t)) for t in reference.simplices}
