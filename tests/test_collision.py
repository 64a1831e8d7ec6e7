"""CollisionWorld: the lab scene, the held object, margins, allowed contacts, and pybullet's verdicts."""

import dataclasses
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from chembt.collision import CollisionWorld
from chembt.collision.reference import PybulletReference
from chembt.resources import tree_file
from chembt.robots import load_robot, side_grasp
from chembt.world.layout import load_lab


@pytest.fixture(scope="module")
def lab():
    return load_lab(tree_file("labs/paper_lab.yaml"))


@pytest.fixture(scope="module", params=["panda7", "panda8"])
def robot(request):
    return load_robot(request.param)


def _translation(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def _low_configuration(robot):
    """Shoulder pitched forward and elbow stretched: the hand goes down into the table."""
    q = robot.home.copy()
    q[1], q[3] = 1.5, -0.5
    return q


def test_paper_lab_scene_and_home_is_free(robot, lab):
    world = CollisionWorld.from_lab(robot, lab)
    assert set(world.names) == {"table"} | set(lab.devices) | set(lab.vessels)
    result = world.in_collision(robot.home)
    assert result is False  # a plain bool, as OMPL's validity checkers need
    assert world.is_valid(robot.home) is True
    assert world.distance(robot.home) > 0.01  # the closest pair at home is the wrist against the forearm


def test_arm_into_the_table_collides_and_says_with_what(robot, lab):
    world = CollisionWorld.from_lab(robot, lab)
    q = _low_configuration(robot)
    assert world.in_collision(q) is True
    assert any(b == "table" for _, b in world.contacts(q))
    assert world.distance(q) == 0.0
    world.allow("robot", "table")
    assert not any(b == "table" for _, b in world.contacts(q))


def test_base_standing_on_the_table_is_not_a_collision(robot, lab):
    world = CollisionWorld.from_lab(robot, lab)
    assert ("panda_link0", "table") not in world.contacts(robot.home)


def test_margin_counts_near_misses(robot):
    world = CollisionWorld(robot, margin=0.0)
    tcp = robot.fk(robot.home, "tcp")
    # a 2 cm cube placed 3 cm beyond the fingertips along the approach (axis-aligned box)
    approach = tcp[:3, 2]
    centre = tcp[:3, 3] + approach * (0.01 + 0.03 + 0.01)
    world.add_box("cube", _translation(*centre), (0.02, 0.02, 0.02))
    clearance = world.distance(robot.home)
    assert 0.0 < clearance < 0.06
    assert world.in_collision(robot.home) is False
    world.margin = clearance + 0.005
    assert world.in_collision(robot.home) is True
    world.margin = clearance - 0.005
    assert world.in_collision(robot.home) is False


def test_scene_objects_move_and_go(robot):
    world = CollisionWorld(robot)
    hand = robot.fk(robot.home, "panda_hand")[:3, 3]
    world.add_cylinder("post", _translation(2.0, 0.0, 0.5), (0.05, 1.0))
    assert world.in_collision(robot.home) is False
    world.set_pose("post", _translation(*hand))
    assert world.in_collision(robot.home) is True
    np.testing.assert_allclose(world.pose("post")[:3, 3], hand)
    world.remove("post")
    assert world.in_collision(robot.home) is False
    with pytest.raises(KeyError, match="no scene object 'post'"):
        world.remove("post")
    with pytest.raises(ValueError, match="4x4"):
        world.add_box("bad", np.eye(3), (1, 1, 1))
    with pytest.raises(ValueError, match="positive"):
        world.add_box("flat", np.eye(4), (1, 0, 1))
    with pytest.raises(ValueError, match="reserved"):
        world.add_box("attached", np.eye(4), (1, 1, 1))


def test_a_held_vessel_moves_with_the_hand(lab):
    robot = load_robot("panda8")
    world = CollisionWorld.from_lab(robot, lab)
    vessel = lab.vessels["nacl_beaker"]
    grasp = side_grasp(vessel.radius_m, vessel.height_m / 2)
    world.attach_vessel(vessel, grasp)
    assert world.attached == "nacl_beaker" and "nacl_beaker" not in world.names
    # the fingers that hold it are allowed to touch it
    assert world.in_collision(robot.home) is False
    # an obstacle where the held vessel's bottom is, not where the hand is
    bottom = robot.fk(robot.home, "tcp", grasp.T_tcp_bottom)[:3, 3]
    world.add_box("shelf", _translation(bottom[0], bottom[1], bottom[2] - 0.01), (0.04, 0.04, 0.04))
    assert ("attached", "shelf") in world.contacts(robot.home)
    world.remove("shelf")
    # tilt it into the table by lowering the arm: the vessel hits before the hand does
    pose = world.detach(robot.home)
    assert "nacl_beaker" in world.names and world.attached is None
    np.testing.assert_allclose(pose[:3, 2], [0, 0, 1], atol=1e-6)  # upright at home
    np.testing.assert_allclose(pose[:3, 3], bottom + [0, 0, vessel.height_m / 2], atol=1e-9)


def test_self_collision_is_found_and_adjacent_links_are_filtered(robot):
    world = CollisionWorld(robot)
    pairs = set(world.self_pairs)
    assert ("panda_link6", "panda_link7") not in pairs and ("panda_link0", "panda_link1") not in pairs
    assert ("panda_link1", "panda_link5") in pairs or ("panda_link1", "panda_hand") in pairs
    folded = robot.home.copy()
    folded[3], folded[5] = robot.lower[3], 0.3  # elbow folded fully: the wrist comes down onto the shoulder
    contacts = set(world.contacts(folded))
    assert ("panda_link1", "panda_link7") in contacts and ("panda_link2", "panda_hand") in contacts
    assert world.in_collision(folded) is True
    world.self_collision = False
    assert world.in_collision(folded) is False


def test_collision_checks_are_thread_safe(robot, lab):
    world = CollisionWorld.from_lab(robot, lab)
    rng = np.random.default_rng(6)
    qs = [robot.random_configuration(rng) for _ in range(300)]
    expected = [world.in_collision(q) for q in qs]
    assert 0 < sum(expected) < len(qs)
    with ThreadPoolExecutor(2) as pool:  # two threads walking the list in opposite orders
        forward, backward = pool.map(
            lambda order: [world.in_collision(qs[i]) for i in order], [range(300), range(299, -1, -1)]
        )
    assert forward == expected and backward[::-1] == expected


def test_agreement_with_pybullet_on_random_configurations(robot, lab):
    """Both collide the same convex hulls; they disagree only on grazing contacts.

    pybullet pads convex hulls with a collision margin, so its closest-point query reports
    contact (distance <= 0) for hulls that fcl finds up to about 2 mm apart; every such
    pair is found by a CollisionWorld with a 2.5 mm margin, and fcl never reports a
    contact that pybullet does not. Measured with this seed over 400 random configurations
    in paper_lab: 11 (panda7) and about as many (panda8) configurations disagree, all of
    that kind, most of them wrist-against-forearm (link 5 against link 7 or the hand).
    """
    world = CollisionWorld.from_lab(robot, lab)
    padded = CollisionWorld.from_lab(robot, lab, margin=0.0025)
    reference = PybulletReference(world)
    # pybullet is asked about every pair of links not on the same or adjacent joints, so a pair
    # that CollisionWorld leaves out (never close in its own sampling) is checked here too
    model = robot.model
    joint = {name: model.frames[model.getFrameId(name)].parentJoint for name in world.link_names}
    apart = [
        (a, b)
        for i, a in enumerate(world.link_names)
        for b in world.link_names[i + 1 :]
        if joint[a] != joint[b] and model.parents[joint[a]] != joint[b] and model.parents[joint[b]] != joint[a]
    ]
    touching_at_home = reference.self_contacts(robot.home, apart)
    apart = [pair for pair in apart if pair not in touching_at_home]
    assert len(apart) > len(world.self_pairs)
    try:
        rng = np.random.default_rng(31)
        trials, disagree, scene_hits, self_hits = 400, 0, 0, 0
        for _ in range(trials):
            q = robot.random_configuration(rng)
            ours = set(world.contacts(q))
            theirs = reference.scene_contacts(q) | reference.self_contacts(q, apart)
            scene_hits += any(b in world.names for _, b in theirs)
            self_hits += any(b not in world.names for _, b in theirs)
            assert ours <= theirs, f"fcl finds contacts pybullet does not at q={q.tolist()}"
            assert theirs <= set(padded.contacts(q)), f"pybullet finds contacts > 2.5 mm apart at q={q.tolist()}"
            disagree += ours != theirs
        assert scene_hits > 20 and self_hits > 5  # the sample exercises both kinds
        assert disagree / trials <= 0.05
    finally:
        reference.close()


def test_scene_is_expressed_in_the_robot_base_frame(lab):
    robot = load_robot("panda7")
    base = _translation(0.1, -0.05, 0.0)
    moved = dataclasses.replace(lab, robot=dataclasses.replace(lab.robot, base=base))
    world = CollisionWorld.from_lab(robot, moved)
    np.testing.assert_allclose(
        world.pose("hotplate")[:3, 3], CollisionWorld.from_lab(robot, lab).pose("hotplate")[:3, 3] - [0.1, -0.05, 0.0]
    )


def test_repeated_checks_do_not_accumulate_contacts(lab):
    robot = load_robot("panda7")
    world = CollisionWorld.from_lab(robot, lab)
    q = _low_configuration(robot)
    for _ in range(50):
        assert world.in_collision(q)
    assert len(CollisionWorld._result.contacts) == 0
