"""Dynamixel Protocol 2.0 packets against the Robotis e-manual's byte strings, and the emulator's firmware."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from chembt.devices import dynamixel as dxl
from chembt.devices.emulators.dynamixel import DynamixelEmulator, ServoModel


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# Protocol 2.0 e-manual examples (ID 1)
EXAMPLES = [
    (dxl.instruction_packet(1, dxl.PING), "FF FF FD 00 01 03 00 01 19 4E"),
    (dxl.status_packet(1, 0, h("06 04 26")), "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"),  # model 1030, fw 38
    (dxl.instruction_packet(1, dxl.READ, h("84 00 04 00")), "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"),
    (dxl.status_packet(1, 0, h("A6 00 00 00")), "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"),
    (dxl.instruction_packet(1, dxl.WRITE, h("74 00 00 02 00 00")), "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89"),
    (dxl.status_packet(1, 0), "FF FF FD 00 01 04 00 55 00 A1 0C"),
]


@pytest.mark.parametrize("packet, manual", EXAMPLES)
def test_packets_match_the_e_manual(packet, manual):
    assert packet == h(manual)


def test_crc16_is_the_0x8005_table_crc():
    assert dxl.crc16(h("FF FF FD 00 01 03 00 01")) == 0x4E19
    assert dxl.crc16(b"123456789") == 0xFEE8  # CRC-16/BUYPASS check value: poly 0x8005, init 0


def test_byte_stuffing_keeps_a_header_out_of_the_body():
    params = h("74 00 FF FF FD 00")
    packet = dxl.instruction_packet(1, dxl.WRITE, params)
    assert packet[7:-2] == h("03 74 00 FF FF FD FD 00")  # stuffed, and counted in the length field
    assert int.from_bytes(packet[5:7], "little") == 3 + len(params) + 1
    assert packet.count(dxl.HEADER) == 1
    decoded = dxl.parse_packet(packet)
    assert decoded.instruction == dxl.WRITE and decoded.params == params


@given(st.integers(0, 252), st.sampled_from([dxl.PING, dxl.READ, dxl.WRITE]), st.binary(max_size=40))
def test_any_packet_round_trips(servo_id, instruction, params):
    packet = dxl.instruction_packet(servo_id, instruction, params)
    assert dxl.unstuff(dxl.stuff(params)) == params
    assert dxl.parse_packet(packet) == dxl.Packet(servo_id, instruction, params)


def test_bad_crc_length_and_header_are_refused():
    good = h("FF FF FD 00 01 03 00 01 19 4E")
    with pytest.raises(ValueError, match="CRC"):
        dxl.parse_packet(good[:-1] + b"\x00")
    with pytest.raises(ValueError, match="length"):
        dxl.parse_packet(good[:5] + b"\x09\x00" + good[7:])
    with pytest.raises(ValueError, match="not a Protocol 2.0"):
        dxl.parse_packet(b"\x00" + good[1:])


def test_split_packet_skips_noise_and_waits_for_the_rest():
    buffer = bytearray(h("00 12 FF FF"))
    assert dxl.split_packet(buffer) == (None, True) and buffer == h("FF FF")  # a header may be arriving
    buffer += h("FD 00 01 03 00 01 19")
    assert dxl.split_packet(buffer)[0] is None
    buffer += h("4E FF")
    raw, _ = dxl.split_packet(buffer)
    assert raw == h("FF FF FD 00 01 03 00 01 19 4E") and buffer == h("FF")


def test_status_errors_and_hardware_bits_have_names():
    assert dxl.describe_error(0x07) == "Access Error"
    assert dxl.describe_error(0x86) == "Data Limit Error, hardware alert"
    assert dxl.describe_hardware_error(1 << 5 | 1 << 2) == "overheating, overload"


# --- the emulator's firmware, driven packet by packet on a manual clock ----------------------


class ManualClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def ask(emulator, instruction, params=b"", servo_id=1):
    replies = emulator.receive(dxl.instruction_packet(servo_id, instruction, params))
    assert len(replies) == 1
    return replies[0][0], (dxl.parse_packet(replies[0][1]) if replies[0][1] else None)


def write(emulator, name, value):
    register = dxl.CONTROL_TABLE[name]
    return ask(emulator, dxl.WRITE, register.address.to_bytes(2, "little") + register.encode(value))[1].error


def read(emulator, name):
    register = dxl.CONTROL_TABLE[name]
    status = ask(emulator, dxl.READ, register.address.to_bytes(2, "little") + register.size.to_bytes(2, "little"))[1]
    assert status.error & 0x7F == 0
    return register.decode(status.params)


@pytest.fixture
def firmware():
    clock = ManualClock()
    return DynamixelEmulator(ServoModel(clock), clock=clock), clock


def test_ping_read_and_command_names(firmware):
    emulator, _ = firmware
    name, status = ask(emulator, dxl.PING)
    assert name == "PING" and status.params == (1120).to_bytes(2, "little") + bytes([46])
    assert read(emulator, "model_number") == 1120 and read(emulator, "present_position") == 2048
    assert ask(emulator, dxl.READ, h("84 00 04 00"))[0] == "READ_132"
    assert emulator.receive(dxl.instruction_packet(7, dxl.PING)) == []  # another servo's ID: silence


def test_firmware_refuses_what_a_real_xm540_refuses(firmware):
    emulator, _ = firmware
    assert write(emulator, "torque_enable", 1) == 0
    assert write(emulator, "operating_mode", 1) == dxl.ACCESS_ERROR  # EEPROM is locked with the torque on
    assert write(emulator, "present_position", 5) == dxl.ACCESS_ERROR  # read only
    assert write(emulator, "torque_enable", 0) == 0
    assert write(emulator, "max_position_limit", 3000) == 0
    assert write(emulator, "goal_position", 3001) == dxl.DATA_LIMIT_ERROR
    assert write(emulator, "goal_velocity", 231) == dxl.DATA_LIMIT_ERROR  # Velocity Limit 230
    assert ask(emulator, 0x77)[1].error == dxl.INSTRUCTION_ERROR
    bad = bytearray(dxl.instruction_packet(1, dxl.PING))
    bad[-1] ^= 0xFF
    ((name, reply),) = emulator.receive(bytes(bad))
    assert name == "CRC" and dxl.parse_packet(reply).error == dxl.CRC_ERROR


def test_position_profile_keeps_the_profile_limits(firmware):
    emulator, clock = firmware
    vmax_units, a_units = 83, 100  # 19.0 rpm (1.99 rad/s), 21458 rev/min^2 (37.5 rad/s^2)
    write(emulator, "profile_velocity", vmax_units)
    write(emulator, "profile_acceleration", a_units)
    write(emulator, "torque_enable", 1)
    write(emulator, "goal_position", 2048 + 1024)  # a quarter turn
    peak, t_arrived = 0.0, None
    while clock.t < 2.0:
        clock.t += 0.01
        speed = abs(read(emulator, "present_velocity")) * dxl.RAD_S_PER_VELOCITY_UNIT
        peak = max(peak, speed)
        if t_arrived is None and read(emulator, "present_position") == 3072 and not read(emulator, "moving"):
            t_arrived = clock.t
    vmax, amax = vmax_units * dxl.RAD_S_PER_VELOCITY_UNIT, a_units * dxl.RAD_S2_PER_ACCELERATION_UNIT
    expected = vmax / amax + (math.pi / 2) / vmax  # trapezoid: ramp up and down, cruise
    assert peak <= vmax + dxl.RAD_S_PER_VELOCITY_UNIT
    assert t_arrived == pytest.approx(expected, abs=0.03)


def test_velocity_mode_and_hardware_error_until_reboot(firmware):
    emulator, clock = firmware
    write(emulator, "operating_mode", dxl.VELOCITY_MODE)
    write(emulator, "profile_acceleration", 0)
    write(emulator, "torque_enable", 1)
    write(emulator, "goal_velocity", -42)  # about -1 rad/s
    clock.t += 1.0
    assert read(emulator, "present_velocity") == -42
    assert read(emulator, "present_position") == pytest.approx(2048 - 42 * 15.63, abs=12)  # ~1 rad in ~1 s
    emulator.trip()  # overload
    name, status = ask(emulator, dxl.PING)
    assert status.error == dxl.ALERT and read(emulator, "hardware_error_status") == 1 << 5
    assert read(emulator, "torque_enable") == 0
    assert write(emulator, "torque_enable", 1) & 0x7F == dxl.RESULT_FAIL
    assert ask(emulator, dxl.REBOOT)[1].error == 0
    assert ask(emulator, dxl.PING)[1].error == 0 and write(emulator, "torque_enable", 1) == 0
