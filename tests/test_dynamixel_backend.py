"""panda8 on the real backend: the layout's robot.servo, preflight and dry run against the emulated
servo, Panda8Arm joining a 7-joint arm and the servo, safe stop, and the CLI (franky absent here)."""

import dataclasses
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from chembt.backends.real import RealBackend, dry_run
from chembt.capabilities import Arm, JointState, WallClock
from chembt.devices.dynamixel import SETTINGS, WristServo
from chembt.devices.emulators import Fault, FaultInjector, start_emulator
from chembt.devices.panda8 import Panda8Arm
from chembt.errors import DeviceError, InputError
from chembt.motion.trajectory import Trajectory
from chembt.resources import tree_file
from chembt.world.layout import ServoPort, load_lab

PAPER_LAB = tree_file("labs/paper_lab.yaml")
SLOW_TEST_LINK = dataclasses.replace(SETTINGS, timeout_s=0.5)  # an emulator thread on a busy 2-core machine


def layout_with(tmp_path, robot_block: str):
    text = PAPER_LAB.read_text(encoding="utf-8")
    start = text.index("robot:\n")
    end = text.index("\n\n", start)
    path = tmp_path / "lab.yaml"
    path.write_text(text[:start] + robot_block.rstrip() + text[end:], encoding="utf-8")
    return path


def test_layout_reads_robot_servo_with_defaults(tmp_path):
    lab = load_lab(layout_with(tmp_path, "robot:\n  model: panda8\n  servo: {port: /dev/ttyUSB1}\n"))
    assert lab.robot.servo == ServoPort("/dev/ttyUSB1", 57600, 1, 0.1, lab.robot.servo.line)
    lab = load_lab(
        layout_with(
            tmp_path,
            "robot:\n  model: panda8\n  servo: {port: /dev/ttyUSB1, baudrate: 1000000, id: 3, timeout: 0.02 s}\n",
        )
    )
    assert (lab.robot.servo.baudrate, lab.robot.servo.id, lab.robot.servo.timeout_s) == (1000000, 3, 0.02)
    assert load_lab(PAPER_LAB).robot.servo is None  # the simulated lab needs none


@pytest.mark.parametrize(
    "block, message",
    [
        (
            "robot:\n  model: panda8\n  servo: {port: /dev/ttyUSB1, baudrate: 9601}\n",
            "robot.servo.baudrate: expected a Dynamixel baud rate",
        ),
        (
            "robot:\n  model: panda8\n  servo: {port: /dev/ttyUSB1, id: 253}\n",
            "robot.servo.id: expected a Dynamixel ID from 0 to 252",
        ),
        ("robot:\n  model: panda8\n  servo: {baudrate: 57600}\n", "robot.servo.port: missing"),
        ("robot:\n  model: panda8\n  servo: {port: /dev/ttyUSB1, speed: 1}\n", "robot.servo.speed: unknown key"),
        (
            "robot:\n  model: panda8\n  servo: {port: /dev/ttyUSB1, timeout: 0 s}\n",
            "robot.servo.timeout: must be positive",
        ),
        ("robot:\n  model: panda7\n  servo: {port: /dev/ttyUSB1}\n", "robot.servo: only panda8 has a wrist servo"),
    ],
)
def test_layout_errors_name_the_key_and_line(tmp_path, block, message):
    path = layout_with(tmp_path, block)
    with pytest.raises(InputError) as caught:
        load_lab(path)
    text = str(caught.value)
    assert message in text and f"{path}:" in text


@pytest.fixture
def bench(tmp_path):
    """paper_lab (panda8) with its devices and the wrist servo on emulator ports."""
    servers = {
        "hotplate": start_emulator("ika"),
        "balance": start_emulator("sartorius"),
        "servo": start_emulator("dynamixel"),
    }
    lab = load_lab(PAPER_LAB)
    lab.devices = {k: dataclasses.replace(d, port=servers[k].path) for k, d in lab.devices.items()}
    lab.robot = dataclasses.replace(lab.robot, servo=ServoPort(servers["servo"].path, timeout_s=0.5))
    yield lab, servers
    for server in servers.values():
        server.stop()


def test_preflight_checks_the_servo_and_refuses_a_missing_arm(bench, tmp_path):
    lab, servers = bench
    with RealBackend(lab, robot_ip=None, camera_source=str(tmp_path / "none.avi")) as backend:
        with pytest.raises(DeviceError) as caught:
            backend.preflight()
    message = str(caught.value)
    assert "servo:" not in message  # it answered and identified itself
    assert "arm: no robot address given" in message
    with RealBackend(lab, robot_ip="172.16.0.2", camera_source=str(tmp_path / "none.avi")) as backend:
        with pytest.raises(DeviceError) as caught:
            backend.preflight()
        servo_check = backend.servo.check()
    assert servo_check.startswith("XM540-W150 (model 1120) firmware 46 id 1 on " + servers["servo"].path)
    try:
        import franky  # noqa: F401
    except ImportError:
        assert "arm: the real arm needs franky" in str(caught.value)
    assert not servers["servo"].emulator.device.torque  # a preflight only reads


def test_a_wrong_or_silent_servo_fails_the_preflight_and_the_dry_run(bench, tmp_path):
    lab, servers = bench
    other = start_emulator("dynamixel", model_number=1020)
    try:
        lab.robot = dataclasses.replace(lab.robot, servo=ServoPort(other.path, timeout_s=0.5))
        with pytest.raises(DeviceError) as caught:
            dry_run(lab, camera_source=str(tmp_path / "none.avi"))
        assert f"servo: Dynamixel servo id 1 on {other.path}: model number 1020" in str(caught.value)
        lab.robot = dataclasses.replace(lab.robot, servo=ServoPort(servers["servo"].path, id=9, timeout_s=0.1))
        with RealBackend(lab, camera_source=str(tmp_path / "none.avi")) as backend:
            with pytest.raises(DeviceError, match=r"servo: Dynamixel servo id 9 on .*no reply .* to 'PING'"):
                backend.preflight(require_arm=False)
    finally:
        other.stop()


def test_panda8_without_robot_servo_is_refused_naming_the_key(bench):
    lab, _ = bench
    lab.robot = dataclasses.replace(lab.robot, servo=None)
    with pytest.raises(InputError, match="robot.servo"):
        RealBackend(lab, robot_ip="172.16.0.2")


class KinematicArm(Arm):
    """A test double for franky's 7 joints: it follows trajectories exactly on the wall clock."""

    def __init__(self, clock):
        self.clock = clock
        self.joint_names = tuple(f"panda_joint{i}" for i in range(1, 8))
        self.q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
        self.trajectory, self.started, self.stopped, self.velocities = None, 0.0, 0, None

    def joint_state(self):
        if self.trajectory is not None:
            self.q = self.trajectory.sample(self.clock.now() - self.started)
        return JointState(self.joint_names, self.q.copy(), np.zeros(7), self.clock.now())

    def follow(self, trajectory):
        assert list(trajectory.joint_names) == list(self.joint_names)
        self.trajectory, self.started = trajectory, self.clock.now()

    def is_following(self):
        return self.trajectory is not None and self.clock.now() - self.started < self.trajectory.duration

    def set_joint_velocities(self, velocities):
        self.velocities = np.asarray(velocities)

    def stop(self):
        self.trajectory = None
        self.stopped += 1


@pytest.fixture
def panda8(request):
    faults = getattr(request, "param", [])
    server = start_emulator("dynamixel", faults=FaultInjector(faults))
    clock = WallClock()
    servo = WristServo(server.path, settings=SLOW_TEST_LINK, clock=clock)
    arm = Panda8Arm(KinematicArm(clock), servo, clock, [f"panda_joint{i}" for i in range(1, 8)] + ["servo_joint"])
    yield arm, server
    servo.close()
    server.stop()


def pour_like(arm, seconds=0.8):
    start = arm.joint_state().positions
    t = np.arange(0, seconds + 1e-9, 0.01)
    s = (1 - np.cos(np.pi * t / seconds)) / 2
    goal = start + np.array([0.2, 0, 0, 0, 0, 0, 0, 0.8])
    return Trajectory(list(arm.joint_names), 0.01, start + s[:, None] * (goal - start))


def test_panda8_arm_follows_with_franky_and_the_servo_together(panda8):
    arm, server = panda8
    state = arm.joint_state()
    assert state.names[-1] == "servo_joint" and state.positions.shape == (8,) and state.positions[7] == 0.0
    trajectory = pour_like(arm)
    with pytest.raises(DeviceError, match="starts servo_joint at 0.500 rad, the servo is at 0.000 rad"):
        shifted = trajectory.positions.copy()
        shifted[:, 7] += 0.5
        arm.follow(Trajectory(trajectory.joint_names, 0.01, shifted))
    arm.follow(trajectory)
    assert arm.arm7.trajectory.positions.shape[1] == 7
    deadline = time.monotonic() + 3
    while arm.is_following() and time.monotonic() < deadline:
        time.sleep(0.02)
    final = arm.joint_state().positions
    assert np.allclose(final[:7], trajectory.positions[-1, :7]) and abs(final[7] - 0.8) < 0.005
    arm.set_joint_velocities(np.array([0, 0, 0, 0, 0, 0, 0.1, -0.5]))
    assert server.emulator.value("operating_mode") == 1 and server.emulator.value("goal_velocity") == -21
    assert arm.arm7.velocities.shape == (7,)
    arm.stop()
    assert server.emulator.value("goal_velocity") == 0 and server.emulator.device.torque and arm.arm7.stopped == 1


@pytest.mark.parametrize("panda8", [[Fault("disconnect", "WRITE_116", after=10)]], indirect=True)
def test_a_servo_lost_mid_motion_stops_the_arm_and_is_raised(panda8):
    arm, _ = panda8
    arm.follow(pour_like(arm))
    with pytest.raises(DeviceError, match="servo_joint stopped following, the arm was stopped: .*connection lost"):
        deadline = time.monotonic() + 3
        while arm.is_following() and time.monotonic() < deadline:
            time.sleep(0.02)
    assert arm.arm7.stopped == 1


def test_an_abort_stops_the_servo_with_its_torque_on(bench, tmp_path):
    lab, servers = bench
    emulated = servers["servo"].emulator
    with pytest.raises(RuntimeError, match="skill crashed"):
        with RealBackend(lab, camera_source=str(tmp_path / "none.avi")) as backend:
            backend.servo.set_velocity(1.0)
            time.sleep(0.2)
            assert emulated.device.velocity > 0
            raise RuntimeError("skill crashed")
    time.sleep(0.3)
    assert emulated.device.torque and emulated.value("goal_velocity") == 0
    assert abs(emulated.device.velocity) < 1.0  # ticks/s: standing, held


def test_cli_emulate_dynamixel_and_probe(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "chembt", "emulate", "dynamixel", "--id", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), proc.stderr.read()

        def probe(*extra):
            return subprocess.run(
                [sys.executable, "-m", "chembt", "devices", "probe", "--driver", "dynamixel", "--port", path, *extra],
                capture_output=True,
                text=True,
                timeout=30,
            )

        found = probe("--id", "2")
        assert found.returncode == 0, found.stderr
        data = json.loads(found.stdout)
        assert data["identity"] == "XM540-W150 (model 1120) firmware 46 id 2"
        assert data["readings"]["position"] == {"value": 0.0, "unit": "rad", "ticks": 2048}
        assert data["readings"]["hardware_error"] == "none" and data["readings"]["torque_enabled"] is False
        silent = probe()  # id 1 is not on this bus
        assert silent.returncode == 4 and "Traceback" not in silent.stderr
        assert f"Dynamixel servo id 1 on {path}: no reply within 0.1 s to 'PING'" in silent.stderr
    finally:
        proc.terminate()
        assert proc.wait(5) == 0


def test_chembt_run_dry_run_checks_panda8s_servo(bench, tmp_path):
    """The user's path: a panda8 layout with robot.servo, the emulators as the bench."""
    import cv2

    lab, servers = bench
    camera = str(tmp_path / "camera.avi")
    writer = cv2.VideoWriter(camera, cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 480))
    for i in range(5):
        writer.write(np.full((480, 640, 3), 20 * i, np.uint8))
    writer.release()
    text = PAPER_LAB.read_text(encoding="utf-8")
    text = text.replace("port: sim", f"port: {servers['hotplate'].path}", 1)
    text = text.replace("port: sim", f"port: {servers['balance'].path}", 1)
    text = text.replace(
        "  model: panda8\n", f"  model: panda8\n  servo: {{port: {servers['servo'].path}, timeout: 0.5 s}}\n"
    )
    layout = tmp_path / "bench.yaml"
    layout.write_text(text, encoding="utf-8")
    from chembt.plan import Action, Goal, Plan

    plan = tmp_path / "plan.json"
    plan.write_text(
        json.dumps(
            Plan(
                "e.xdl",
                "paper_lab",
                "panda8",
                goals=[Goal(1, "heat", [Action("heat", {"vessel": "dish", "temperature_c": 80.0})])],
            ).to_json()
        ),
        encoding="utf-8",
    )
    dry = subprocess.run(
        [
            sys.executable,
            "-m",
            "chembt",
            "run",
            str(plan),
            "--lab",
            str(layout),
            "--backend",
            "real",
            "--camera",
            camera,
            "--dry-run",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert dry.returncode == 0, dry.stderr
    assert f"ok   servo: XM540-W150 (model 1120) firmware 46 id 1 on {servers['servo'].path}" in dry.stdout
    assert not servers["servo"].emulator.device.torque  # a dry run only reads
