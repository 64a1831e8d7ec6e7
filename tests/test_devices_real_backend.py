"""The real backend against emulated devices and a recorded camera: preflight, dry run, safety."""

import dataclasses
import sys
import time

import cv2
import numpy as np
import pytest

from chembt.backends.real import RealBackend, dry_run
from chembt.devices.emulators import start_emulator
from chembt.devices.franka import waypoint_samples
from chembt.errors import DeviceError, InputError
from chembt.motion.trajectory import Trajectory
from chembt.plan import Action, Goal, Loop, Plan
from chembt.resources import tree_file
from chembt.world.layout import load_lab


@pytest.fixture
def camera_file(tmp_path):
    """A recorded 640x480 stream, opened by OpenCV as a camera would be."""
    path = tmp_path / "camera.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 480))
    for i in range(20):
        writer.write(np.full((480, 640, 3), 10 * i, np.uint8))
    writer.release()
    return str(path)


@pytest.fixture
def bench():
    """paper_lab with its devices on emulator ports instead of 'sim'."""
    servers = {"hotplate": start_emulator("ika"), "balance": start_emulator("sartorius")}
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    lab.devices = {k: dataclasses.replace(d, port=servers[k].path) for k, d in lab.devices.items()}
    yield lab, servers
    for server in servers.values():
        server.stop()


def wait_for(condition, timeout=1.0):
    """Commands get no reply: wait until the emulator has acted on them."""
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.005)
    return condition()


def changing_commands(events):
    """Commands that switch or set something (a dry run must send none)."""
    return [
        e["command"]
        for e in events
        if e["kind"] == "device_command"
        and not (
            e["command"].startswith(("IN_", "STATUS_")) or e["command"] in ("ESC P", "ESC x1_", "ESC x2_", "ESC x3_")
        )
    ]


def heat_plan(temperature_c):
    return Plan(
        "exp.xdl",
        "paper_lab",
        "panda8",
        goals=[
            Goal(1, "heat the dish", [Action("heat", {"vessel": "dish", "temperature_c": temperature_c})]),
            Goal(2, "dissolve", [Loop([Action("stir", {"speed_rpm": 300})], Action("observe_turbidity", {}))]),
        ],
    )


def test_dry_run_checks_devices_camera_and_plan_and_changes_nothing(bench, camera_file):
    lab, servers = bench
    events = []
    checks = dry_run(lab, heat_plan(80.0), camera_source=camera_file, on_event=events.append)
    parts = {c.part: c for c in checks}
    assert parts["hotplate"].ok and "IKARET 1102" in parts["hotplate"].detail
    assert parts["balance"].ok and "BCE224I-1S" in parts["balance"].detail
    assert parts["camera"].ok and "640x480" in parts["camera"].detail
    assert parts["plan 1: heat"].ok and "vessels.dish.max_temperature" in parts["plan 1: heat"].detail
    assert changing_commands(events) == []
    assert not servers["hotplate"].emulator.device.heater_on


def test_dry_run_refuses_a_plan_above_the_vessels_limit(bench, camera_file):
    lab, _ = bench
    with pytest.raises(DeviceError) as caught:
        dry_run(lab, heat_plan(150.0), camera_source=camera_file)
    assert "150 °C above 120 °C (vessels.dish.max_temperature)" in str(caught.value)


def test_preflight_refuses_without_arm_and_names_every_missing_part(bench, tmp_path):
    lab, servers = bench
    silent = start_emulator("ika")  # a hotplate where the balance should be: SBI gets no answer
    try:
        lab.devices["balance"] = dataclasses.replace(lab.devices["balance"], port=silent.path)
        lab.devices["balance"].serial.timeout_s = 0.2
        with RealBackend(lab, robot_ip=None, camera_source=str(tmp_path / "no-camera.avi")) as backend:
            with pytest.raises(DeviceError) as caught:
                backend.preflight()
    finally:
        silent.stop()
    message = str(caught.value)
    assert "preflight failed, nothing was started" in message
    assert f"balance: Sartorius balance 'balance' on {silent.path}: no reply" in message
    assert "camera:" in message and "OpenCV cannot open it" in message
    assert "arm: no robot address given" in message
    assert "hotplate:" not in message  # the hotplate answered


def test_an_arm_without_franky_says_how_to_install_it(bench, camera_file):
    pytest.importorskip("chembt")
    try:
        import franky  # noqa: F401

        pytest.skip("franky is installed here")
    except ImportError:
        pass
    lab, _ = bench
    lab.robot = dataclasses.replace(lab.robot, model="panda7")
    with RealBackend(lab, robot_ip="172.16.0.2", camera_source=camera_file) as backend:
        with pytest.raises(DeviceError, match=r"arm: the real arm needs franky: pip install 'chembt\[franka\]'"):
            backend.preflight()


def test_panda8_is_refused_on_the_real_arm(bench):
    lab, _ = bench
    with pytest.raises(InputError, match="robot.model"):
        RealBackend(lab, robot_ip="172.16.0.2")


def test_a_device_left_on_sim_is_an_input_error_naming_the_key():
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    with pytest.raises(InputError) as caught:
        RealBackend(lab)
    assert "devices.hotplate.port" in str(caught.value) and "devices.balance.port" in str(caught.value)
    assert "paper_lab.yaml:" in str(caught.value)


def test_vessel_limit_watchdog_and_everything_off_on_abort(bench, camera_file):
    lab, servers = bench
    emulated = servers["hotplate"].emulator
    with pytest.raises(RuntimeError, match="skill crashed"):
        with RealBackend(lab, camera_source=camera_file) as backend:
            hotplate = backend.devices["hotplate"]
            with pytest.raises(InputError, match="outside 0..120"):  # the dish on the plate allows 120 °C
                hotplate.set_temperature(150)
            hotplate.set_temperature(90)
            hotplate.set_stir_speed(300)
            hotplate.start_heater()
            hotplate.start_stirrer()
            assert wait_for(lambda: emulated.device.heater_on and emulated.device.motor_on)
            assert emulated.watchdog_mode == 1  # armed before heating
            raise RuntimeError("skill crashed")
    assert wait_for(lambda: not emulated.device.heater_on and not emulated.device.motor_on)


def test_chembt_run_backend_real_dry_run_and_refusal(bench, camera_file, tmp_path):
    """The user's path: a plan file, a layout with serial ports, the emulators as the bench."""
    import json
    import subprocess
    import sys

    lab, servers = bench
    text = tree_file("labs/paper_lab.yaml").read_text(encoding="utf-8")
    text = text.replace("port: sim", f"port: {servers['hotplate'].path}", 1)
    text = text.replace("port: sim", f"port: {servers['balance'].path}", 1)
    text = text.replace("model: panda8", "model: panda7")
    layout = tmp_path / "bench.yaml"
    layout.write_text(text, encoding="utf-8")
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(heat_plan(80.0).to_json()), encoding="utf-8")

    def run(*extra):
        return subprocess.run(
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
                camera_file,
                *extra,
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )

    dry = run("--dry-run")
    assert dry.returncode == 0, dry.stderr
    assert "ok   hotplate: IKARET 1102" in dry.stdout and "ok   camera: 640x480 frame" in dry.stdout
    refused = run()  # no --robot-ip: the arm cannot report its state
    assert refused.returncode == 4, refused.stderr
    assert "preflight failed, nothing was started" in refused.stderr and "arm:" in refused.stderr
    assert "Traceback" not in refused.stderr
    assert not servers["hotplate"].emulator.device.heater_on


def test_franky_waypoints_keep_the_trajectory_and_its_timing():
    t = np.arange(0, 2.001, 0.01)
    positions = np.stack([np.sin(t + j) for j in range(7)], axis=1)
    trajectory = Trajectory([f"panda_joint{j + 1}" for j in range(7)], 0.01, positions)
    samples = waypoint_samples(trajectory, step_s=0.05)
    assert len(samples) == 40
    assert sum(ms for _, _, ms in samples) == pytest.approx(2000, abs=len(samples))  # the planned pace
    assert np.allclose(samples[-1][0], positions[-1]) and not samples[-1][1].any()  # ends at rest
    for k, (q, v, _) in enumerate(samples[:-1]):
        assert np.allclose(q, positions[5 * (k + 1)]) and np.allclose(v, trajectory.velocities[5 * (k + 1)])
    assert len(waypoint_samples(Trajectory(trajectory.joint_names, 0.01, positions[:1]))) == 1


def test_leaving_the_bench_on_an_error_with_a_dead_hotplate_says_it_may_still_be_on(bench, camera_file):
    lab, servers = bench
    with pytest.raises(RuntimeError, match="skill crashed") as caught:
        with RealBackend(lab, camera_source=camera_file, polled=False) as backend:
            backend.devices["hotplate"].start_heater()
            servers["hotplate"].disconnect()  # the cable pulled ...
            with pytest.raises(DeviceError, match="connection lost"):  # ... and the next reading finds it out
                backend.devices["hotplate"].read_plate_temperature()
            raise RuntimeError("skill crashed")
    notes = getattr(caught.value, "__notes__", [])
    if sys.version_info >= (3, 11):
        path = servers["hotplate"].path
        assert len(notes) == 2 and all(
            n.startswith(f"warning: hotplate hotplate (port {path}) may still be ")
            and "stop command failed: DeviceError:" in n
            and "connection lost" in n
            for n in notes
        ), notes
        assert [n.split(" may still be ")[1].split(":")[0] for n in notes] == ["heating", "stirring"]  # not the balance
