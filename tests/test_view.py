"""The 3-D view's record (scene, joint states, believed vessel poses, paths) and its replay; the viser server."""

import socket
from pathlib import Path

import numpy as np
import pytest
from cdp import free_port

from chembt.bt.belief import SceneBelief, install
from chembt.bt.record import RunRecord, read_events
from chembt.bt.skill import clear_blackboard
from chembt.resources import DEFAULT_LAB, tree_file
from chembt.robots import load_robot
from chembt.testing.fakes import FakeBackend, line_trajectory
from chembt.view.state import PERIOD_S, Replay, StateSampler, matrix, pose7
from chembt.world.layout import load_lab

RECORD = Path(__file__).parent / "data" / "nacl_record"


class Exec:
    """What a view is given after each tick: the clock and the running skills."""

    def __init__(self, clock, skills=()):
        self.clock = clock
        self.skills = list(skills)

    def running_skills(self):
        return self.skills


class Moving:
    """A running skill as the sampler sees it: a name and a follower with a trajectory."""

    def __init__(self, trajectory):
        self.name = "constrained_move"
        self.follower = type("F", (), {"trajectory": trajectory})()


@pytest.fixture
def bench(tmp_path):
    clear_blackboard()
    lab = load_lab(tree_file(DEFAULT_LAB))
    backend = FakeBackend()
    robot = load_robot("panda7")
    backend.arm.q = np.array([0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.8])
    belief = install(SceneBelief.from_lab(lab))
    record = RunRecord(tmp_path / "run", clock=backend.clock)
    return lab, backend, robot, belief, record


def states(record):
    return [e for e in read_events(record.directory) if e["kind"] == "state"]


def test_the_sampler_writes_the_scene_once_and_states_at_10_hz_only_when_something_changed(bench):
    lab, backend, robot, belief, record = bench
    sampler = StateSampler(record, backend, robot, lab, "panda7")
    executive = Exec(backend.clock)
    for _ in range(100):  # one second of ticks, nothing moving
        sampler.update(executive)
        backend.step(0.01)
    events = read_events(record.directory)
    assert [e["kind"] for e in events] == ["scene", "state"]  # the first state holds everything; still after that
    scene, first = events
    assert (
        set(scene["vessels"]) == set(lab.vessels) and scene["robot"] == "panda7" and scene["camera"]["fov_y_rad"] > 0.5
    )
    assert first["q"] == pytest.approx(backend.arm.q.tolist(), abs=1e-4) and set(first["vessels"]) == set(lab.vessels)
    assert matrix(first["vessels"]["dish"]) == pytest.approx(lab.vessels["dish"].pose, abs=2e-4)

    goal = backend.arm.q + 0.3
    trajectory = line_trajectory(backend.arm.q, goal, duration=1.0)
    backend.arm.follow(trajectory)
    executive.skills = [Moving(trajectory)]
    for _ in range(100):
        sampler.update(executive)
        backend.step(0.01)
    moving = states(record)[1:]
    assert 9 <= len(moving) <= 11  # 10 Hz of the run clock while the arm moves
    assert all("vessels" not in e for e in moving)  # the vessels stood still
    times = [e["t"] for e in moving]
    assert np.diff(times) == pytest.approx(np.full(len(times) - 1, PERIOD_S), abs=0.011)
    paths = [e for e in read_events(record.directory) if e["kind"] == "path"]
    assert len(paths) == 1 and len(paths[0]["tcp"]) == 48  # the planned path once, as TCP points
    tcp_end = (lab.robot.base @ robot.fk(goal, "tcp"))[:3, 3]
    assert paths[0]["tcp"][-1] == pytest.approx(tcp_end.tolist(), abs=1e-3)


def test_a_held_vessel_is_where_the_hand_holds_it_by_forward_kinematics(bench):
    lab, backend, robot, belief, record = bench
    sampler = StateSampler(record, backend, robot, lab, "panda7")
    in_tcp = np.eye(4)
    in_tcp[:3, 3] = (0.0, 0.0, 0.02)
    belief.hold("water_beaker", in_tcp, 0.0)
    sampler.update(Exec(backend.clock))
    backend.arm.q = backend.arm.q + 0.05
    backend.step(0.2)
    sampler.update(Exec(backend.clock))
    last = states(record)[-1]
    expected = lab.robot.base @ robot.fk(backend.arm.q, "tcp") @ in_tcp
    assert matrix(last["vessels"]["water_beaker"]) == pytest.approx(expected, abs=2e-4)
    assert set(last["vessels"]) == {"water_beaker"}  # only what moved


def test_the_replay_interpolates_motion_holds_across_stillness_and_tracks_contents():
    events = [
        {
            "t": 0.0,
            "kind": "scene",
            "robot": "panda7",
            "base": pose7(np.eye(4)),
            "vessels": {
                "beaker": {
                    "radius_m": 0.035,
                    "height_m": 0.095,
                    "pose": pose7(np.eye(4)),
                    "liquids": {"water": 150.0},
                    "solids": {},
                },
                "dish": {
                    "radius_m": 0.045,
                    "height_m": 0.016,
                    "pose": pose7(np.eye(4)),
                    "liquids": {},
                    "solids": {"nacl": 12.0},
                },
            },
        },
        {"t": 0.0, "kind": "state", "q": [0.0] * 7},
        {"t": 0.1, "kind": "state", "q": [0.1] * 7},
        {"t": 5.0, "kind": "state", "q": [0.2] * 7},  # still from 0.1 to 4.9 s: nothing written
        {"t": 6.0, "kind": "pour_done", "vessel": "beaker", "target": "dish", "reagent": "water", "reading_g": 10.0},
        {
            "t": 7.0,
            "kind": "status",
            "id": "a",
            "node": "pour beaker dish",
            "skill": "pour",
            "status": "RUNNING",
            "message": "pouring",
        },
        {"t": 7.5, "kind": "progress", "node": "pour beaker dish", "done": 2.0, "total": 4.0, "unit": "g"},
    ]
    replay = Replay(events)
    assert replay.joints_at(0.05) == pytest.approx([0.05] * 7)
    assert replay.joints_at(3.0) == pytest.approx([0.1] * 7)  # held, not a slow drift over the still gap
    before, after = replay.at(5.5), replay.at(8.0)
    assert before.contents["beaker"]["liquids"]["water"] == 150.0
    assert after.contents["beaker"]["liquids"]["water"] == pytest.approx(150.0 - 10.0 / 0.9982, abs=1e-3)
    assert after.contents["dish"]["liquids"]["water"] == pytest.approx(10.0 / 0.9982, abs=1e-3)
    total, solid = after.level("dish")
    assert solid == pytest.approx(12.0 / 1.2 * 1e-6 / (np.pi * 0.045**2)) and total > solid
    assert (after.skill, after.feedback, after.progress) == ("pour beaker dish", "pouring", (2.0, 4.0, "g"))
    with pytest.raises(Exception, match="no scene event"):
        Replay(events[1:])


def test_the_recorded_run_replays_its_images_and_vessels():
    replay = Replay(read_events(RECORD), RECORD)
    assert replay.image_at(80.0) is None and replay.image_at(90.0).name == "turbidity_000087.32_5.png"
    state = replay.at(50.0)  # the salt beaker in the hand, pouring
    assert state.skill.startswith("pour nacl_beaker") and state.q is not None
    held = matrix(state.poses["nacl_beaker"])
    standing = matrix(replay.at(replay.start).poses["nacl_beaker"])
    assert np.linalg.norm(held[:3, 3] - standing[:3, 3]) > 0.05  # carried away from where it stood


def test_the_replay_server_draws_the_record_and_follows_its_slider():
    pytest.importorskip("viser")
    from chembt.view.server import ReplayView

    view = ReplayView(RECORD, port=free_port(), at=50.0)
    try:
        assert view.slider.value == 50.0 and view.url.startswith("http://127.0.0.1:")
        frame = view.scene.vessels["nacl_beaker"][0]
        assert np.asarray(frame.position) == pytest.approx(view.replay.at(50.0).poses["nacl_beaker"][:3], abs=1e-6)
        assert "pour nacl_beaker" in view.scene.panel.content
        view.slider.value = 200.0  # as a user drags it
        assert "t = 200.0 s" in view.scene.panel.content
        assert view.scene.image.visible  # the image the camera had taken by then
        assert view.scene.path is not None
    finally:
        view.stop()


def test_the_live_view_follows_the_record_as_it_is_written(bench):
    pytest.importorskip("viser")
    from chembt.view.server import LiveBrowserView

    lab, backend, robot, belief, record = bench
    view = LiveBrowserView(record, "panda7", port=free_port())
    try:
        sampler = StateSampler(record, backend, robot, lab, "panda7")
        executive = Exec(backend.clock)
        sampler.update(executive)
        view.update(executive, force=True)
        assert view.scene is not None and view.state.q == pytest.approx(backend.arm.q.tolist(), abs=1e-4)
        record.event("status", id="x", node="stir dish", skill="stir", status="RUNNING", message="stirring 10 of 60 s")
        view.update(executive, force=True)
        assert "stir dish" in view.scene.panel.content and "stirring 10 of 60 s" in view.scene.panel.content
    finally:
        view.close(None)
    with pytest.raises(Exception, match="--port"):
        busy = socket.socket()
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        try:
            LiveBrowserView(record, "panda7", port=busy.getsockname()[1])
        finally:
            busy.close()


def test_poses_round_trip_through_the_record_at_every_angle():
    from scipy.spatial.transform import Rotation

    rotations = [
        *Rotation.random(200, random_state=3).as_matrix(),
        np.eye(3),
        np.diag([1.0, -1, -1]),
        np.diag([-1.0, 1, -1]),
        np.diag([-1.0, -1, 1]),
    ]  # half turns about each axis: the branches other than the trace's
    for R in rotations:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, (0.5, -0.25, 0.125)
        p7 = pose7(T)
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        assert min(np.abs(np.subtract(p7[3:], [w, x, y, z])).max(), np.abs(np.add(p7[3:], [w, x, y, z])).max()) < 1e-4
        assert matrix(p7) == pytest.approx(T, abs=3e-4)
