"""The Dynamixel driver and WristServo against the XM540-W150 emulator on a pty, with each injected fault."""

import math
import time
from dataclasses import replace

import numpy as np
import pytest

from chembt.devices import dynamixel as dxl
from chembt.devices.dynamixel import Dynamixel, WristServo
from chembt.devices.emulators import Fault, FaultInjector, start_emulator
from chembt.errors import DeviceError
from chembt.robots.urdf import SERVO

LINK = replace(dxl.SETTINGS, timeout_s=0.5)  # the emulator's thread on a busy 2-core machine; fault tests use 0.1 s


@pytest.fixture
def emulated():
    """start(faults=..., **emulator options) -> a served XM540; all stopped afterwards."""
    servers = []

    def start(*faults, **options):
        server = start_emulator("dynamixel", faults=FaultInjector(list(faults)), **options)
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.stop()
        assert server.error is None


def test_units_zero_direction_and_limits_follow_the_urdf():
    servo = WristServo.__new__(WristServo)  # conversions only: no port
    servo.zero_tick, servo.direction = 2048, 1
    assert servo.ticks(0.0) == 2048 and servo.ticks(math.pi / 2) == 3072 and servo.ticks(-math.pi) == 0
    assert servo.radians(2048 + 1) == pytest.approx(math.radians(0.087890625))
    assert servo.velocity_units(1.0) == round(1.0 / (0.229 * 2 * math.pi / 60))  # 42
    assert servo.rad_s(42) == pytest.approx(42 * 0.229 * 2 * math.pi / 60)
    servo.direction = -1
    assert servo.ticks(0.5) == 2048 - round(0.5 / dxl.RAD_PER_TICK) and servo.radians(
        servo.ticks(0.5)
    ) == pytest.approx(0.5, abs=1e-3)


def test_check_identifies_the_xm540_and_every_packet_reaches_on_event(emulated):
    server = emulated()
    events = []
    servo = WristServo(server.path, settings=LINK, on_event=events.append)
    try:
        assert servo.lower == SERVO.lower and servo.upper == SERVO.upper and servo.velocity_limit == SERVO.velocity
        detail = servo.check()
        assert detail.startswith("XM540-W150 (model 1120) firmware 46 id 1") and "0.000 rad, torque off" in detail
    finally:
        servo.close()
    commands = [e for e in events if e["kind"] == "device_command"]
    replies = [e for e in events if e["kind"] == "device_reply"]
    assert commands[0]["command"] == "PING" and commands[0]["raw"] == "ff ff fd 00 01 03 00 01 19 4e"
    assert len(commands) == len(replies) == server.commands
    assert all(e["port"] == server.path and "stamp" in e for e in events)


def test_a_servo_that_is_not_an_xm540_is_named(emulated):
    server = emulated(model_number=1020)  # an XM430-W350
    servo = WristServo(server.path, settings=LINK)
    try:
        with pytest.raises(DeviceError, match=f"on {server.path}: model number 1020 .*expected 1120"):
            servo.identify()
    finally:
        servo.close()


@pytest.mark.parametrize(
    "fault",
    [Fault("drop", "PING"), Fault("garble", "PING"), Fault("lose", "PING"), Fault("late", "PING", delay_s=0.15)],
)
def test_one_lost_or_broken_reply_is_retried(emulated, fault):
    server = emulated(fault)
    events = []
    link = Dynamixel(server.path, on_event=events.append, settings=replace(dxl.SETTINGS, timeout_s=0.1))
    try:
        assert link.ping() == (1120, 46)
    finally:
        link.close()
    assert server.faults.log == [("PING", fault.kind)]
    faults = [e["fault"] for e in events if e["kind"] == "device_fault"]
    # line noise on the header or the length field leaves no packet to read: a timeout
    assert faults in ([["garbled"], ["timeout"]] if fault.kind == "garble" else [["timeout"]])


@pytest.mark.parametrize("kind", ["drop", "garble", "lose"])
def test_two_in_a_row_is_an_error_naming_the_port_and_instruction(emulated, kind):
    server = emulated(Fault(kind, "WRITE_116", count=2))
    servo = WristServo(server.path)
    try:
        servo.move_to(0.0)  # configures, then one goal: both goals' statuses are hit
    except DeviceError as exc:
        message = str(exc)
    else:
        pytest.fail("no error")
    finally:
        servo.close()
    assert f"Dynamixel servo id 1 on {server.path}" in message and "WRITE goal_position (116)" in message
    assert "tried 2 times" in message


def test_a_disconnect_is_an_error_and_a_wrong_speed_gets_no_answer(emulated):
    server = emulated(Fault("disconnect", "READ_128"))
    servo = WristServo(server.path)
    try:
        with pytest.raises(
            DeviceError, match=f"on {server.path}: connection lost while sending 'READ present_velocity"
        ):
            servo.joint_state()
    finally:
        servo.close()
    other = emulated()
    fast = Dynamixel(other.path, settings=replace(dxl.SETTINGS, baudrate=115200, timeout_s=0.05))
    try:
        with pytest.raises(DeviceError, match="no reply within 0.05 s to 'PING'"):
            fast.ping()
    finally:
        fast.close()
    assert other.noise > 0


def test_status_errors_and_a_hardware_error_are_named(emulated):
    server = emulated()
    servo = WristServo(server.path, settings=LINK)
    try:
        servo.move_to(0.5)  # position mode, limits written, torque on
        assert server.emulator.value("max_position_limit") == servo.ticks(SERVO.upper)
        with pytest.raises(DeviceError, match=r"WRITE operating_mode \(11\) = 1 answered Access Error"):
            servo.servo.write("operating_mode", 1)
        with pytest.raises(DeviceError, match=r"WRITE goal_position \(116\) = 4000 answered Data Limit Error"):
            servo.servo.write("goal_position", 4000)
        with pytest.raises(DeviceError, match="outside -2..2 rad"):
            servo.move_to(2.5)
        with pytest.raises(DeviceError, match="beyond its 2 rad/s limit"):
            servo.set_velocity(-3.0)
        server.emulator.trip()  # overload: the servo switches its torque off
        with pytest.raises(DeviceError, match=r"hardware error \(overload\) after PING.*power it off and on"):
            servo.servo.ping()
        with pytest.raises(DeviceError, match=r"hardware error \(overload\)"):
            servo.check()  # the preflight's check
        servo.servo.reboot()
        assert "torque off" in servo.check()
    finally:
        servo.close()


def test_follow_streams_the_trajectory_and_ends_on_its_last_sample(emulated):
    server = emulated()
    events = []
    servo = WristServo(server.path, settings=LINK, on_event=events.append)
    try:
        times = np.arange(0.0, 1.0001, 0.01)
        positions = 0.9 * (1 - np.cos(np.pi * times)) / 2  # 0 -> 0.9 rad, at most 1.41 rad/s, 4.4 rad/s^2
        start = servo._now()
        servo.follow(times, positions, start=start)
        errors = []
        while servo.is_following():
            q, _, stamp = servo.joint_state()
            errors.append(abs(q - np.interp(stamp - start, times, positions)))
            time.sleep(0.01)
        q, v, _ = servo.joint_state()
        assert servo.stream_error is None
        assert abs(q - 0.9) <= dxl.SETTLED_RAD and abs(v) < 0.05
        assert max(errors) < 0.08  # rad (about 0.02 on an idle machine: tools/bench_servo.py)
        assert servo.goals_sent >= 25  # about 50 a second on an idle machine; a loaded one streams fewer (38 seen)
        n_before = len(events)
        servo.drain_events()
        assert [e for e in events if e.get("command", "").startswith("WRITE goal_position")]
        assert len(events) >= n_before
        with pytest.raises(DeviceError, match="takes servo_joint to 0.000..2.100 rad, outside -2..2 rad"):
            servo.follow(times, np.linspace(0, 2.1, len(times)))
    finally:
        servo.close()


def test_velocity_mode_stops_inside_the_limit_and_stop_keeps_the_torque_on(emulated):
    server = emulated()
    servo = WristServo(server.path, settings=LINK)
    try:
        servo.move_to(1.0)
        deadline = time.monotonic() + 2
        while abs(servo.joint_state()[0] - 1.0) > 0.01 and time.monotonic() < deadline:
            time.sleep(0.02)
        servo.set_velocity(2.0)
        assert server.emulator.value("operating_mode") == dxl.VELOCITY_MODE and servo.mode == dxl.VELOCITY_MODE
        highest, gaps, last = 0.0, [], time.monotonic()
        for _ in range(80):  # the backend's step calls guard every tick
            servo.guard()
            gaps.append(time.monotonic() - last)
            last = time.monotonic()
            highest = max(highest, servo.joint_state()[0])
            time.sleep(0.01)
        # braked in time, not long before; a machine too busy to call guard within its
        # period overshoots by what the servo travels in the extra time
        late = max(0.0, max(gaps) - dxl.GUARD_PERIOD_S)
        assert 1.6 < highest <= SERVO.upper + SERVO.velocity * late
        servo.set_velocity(2.0)  # at the limit: only back inside
        assert server.emulator.value("goal_velocity") == 0
        servo.set_velocity(-1.0)
        time.sleep(0.1)
        servo.stop()
        time.sleep(0.4)
        assert server.emulator.device.torque and server.emulator.value("goal_velocity") == 0
        assert abs(servo.joint_state()[1]) < 0.05
    finally:
        servo.close()
    assert server.emulator.device.torque  # closing the port does not let go either


def test_eeprom_is_written_once_and_a_new_session_does_not_let_go(emulated):
    server = emulated()

    def session():
        events = []
        servo = WristServo(server.path, settings=LINK, on_event=events.append)
        try:
            servo.move_to(0.3)
        finally:
            servo.close()
        return [e["command"] for e in events if e["kind"] == "device_command" and e["command"].startswith("WRITE")]

    first = session()
    assert {
        "WRITE torque_enable (64) = 0",
        "WRITE min_position_limit (52) = 744",
        "WRITE max_position_limit (48) = 3352",
    } <= set(first)
    second = session()  # the limits are already there and the torque on: no EEPROM write, no torque off
    assert not [
        c
        for c in second
        if c.startswith(
            ("WRITE torque_enable (64) = 0", "WRITE min_", "WRITE max_", "WRITE drive_mode", "WRITE operating_mode")
        )
    ]
    assert server.emulator.device.torque
