"""NAMUR bytes and the IKA emulator's firmware, without a serial port (fast)."""

import pytest

from chembt.devices import namur
from chembt.devices.emulators import make_emulator


class ManualClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_commands_end_with_space_cr_lf_and_watchdog_values_are_attached():
    assert namur.command("IN_PV_1") == b"IN_PV_1 \r\n"
    assert namur.command("OUT_SP_1", 60) == b"OUT_SP_1 60 \r\n"
    assert (
        namur.command("OUT_SP_1", 60.25) == b"OUT_SP_1 60.2 \r\n"
        or namur.command("OUT_SP_1", 60.25) == b"OUT_SP_1 60.3 \r\n"
    )
    assert namur.command("OUT_WD1@", 30) == b"OUT_WD1@30 \r\n"
    assert namur.command("OUT_SP_12@", 25) == b"OUT_SP_12@25 \r\n"
    with pytest.raises(ValueError):
        namur.command("OUT_NAME", "X" * 90)


@pytest.mark.parametrize("raw", [b"23.5 1 \r\n", b"23.5 1\r\n"])
def test_value_replies_with_and_without_the_space(raw):
    assert namur.parse_value(raw, 1) == 23.5


@pytest.mark.parametrize("raw", [b"23.5 2\r\n", b"23.5\r\n", b"2\xa3.5 1\r\n", b"23.5 1", b"abc 1\r\n"])
def test_bad_value_replies_are_value_errors(raw):
    with pytest.raises(ValueError):
        namur.parse_value(raw, 1)


def test_status_word_and_echo():
    assert namur.parse_status(b"1041 90 \r\n") == 1041
    assert namur.parse_echo(b"50.0\r\n") == 50.0
    assert namur.status_reply(1049) == b"1049 90 \r\n"


def test_emulator_answers_reads_and_stays_silent_on_sets_and_unknown_commands():
    emu = make_emulator("ika")
    replies = dict(emu.receive(b"IN_PV_2 \r\nOUT_SP_1 70 \r\nIN_SP_1\r\nBOGUS\r\nIN_NAME \r\n"))
    assert replies["IN_PV_2"] == b"22.0 2 \r\n"
    assert replies["OUT_SP_1"] is None and replies["BOGUS"] is None
    assert replies["IN_SP_1"] == b"70.0 1 \r\n"
    assert replies["IN_NAME"] == b"IKARET \r\n"
    # out of range: ignored, the setpoint stays
    emu.receive(b"OUT_SP_1 400 \r\n")
    assert emu.receive(b"IN_SP_1 \r\n") == [("IN_SP_1", b"70.0 1 \r\n")]


def test_emulator_without_the_space_and_split_across_reads():
    emu = make_emulator("ika", space_before_crlf=False)
    assert emu.receive(b"IN_PV") == []
    assert emu.receive(b"_4 \r\n") == [("IN_PV_4", b"0.0 4\r\n")]


def test_scale_status_word_bits_follow_the_scale():
    clock = ManualClock()
    emu = make_emulator("ika", clock=clock)
    word = namur.parse_status(emu.receive(b"STATUS_90 \r\n")[0][1])
    assert word == 1 << namur.STATUS_POWER_ON | 1 << namur.STATUS_STABLE
    emu.device.put(120.0)
    emu.receive(b"START_90 \r\n")
    word = namur.parse_status(emu.receive(b"STATUS_90 \r\n")[0][1])
    assert word >> namur.STATUS_SCALE_ON & 1 and word >> namur.STATUS_TARE_DONE & 1
    assert not word >> namur.STATUS_STABLE & 1  # the load just changed
    clock.t += 10.0
    word = namur.parse_status(emu.receive(b"STATUS_90 \r\n")[0][1])
    assert word == 1041 | 1 << namur.STATUS_TARE_DONE  # 1049: stable, tared, on, powered
    assert emu.receive(b"IN_PV_90 \r\n")[0][1] == b"120.0 90 \r\n"  # taring happened before the load was seen


def test_watchdog_mode_1_switches_off_and_blocks_start_until_reset():
    clock = ManualClock()
    emu = make_emulator("ika", clock=clock)
    emu.receive(b"OUT_SP_1 60 \r\nSTART_1 \r\nOUT_SP_4 300 \r\nSTART_4 \r\nOUT_WD1@20 \r\n")
    assert emu.device.heater_on and emu.device.motor_on
    clock.t += 15.0
    emu.poll()
    assert emu.device.heater_on
    emu.receive(b"IN_PV_2 \r\n")  # any command feeds the watchdog
    clock.t += 19.0
    emu.poll()
    assert emu.device.heater_on
    clock.t += 2.0
    emu.poll()
    assert not emu.device.heater_on and not emu.device.motor_on
    emu.receive(b"START_1 \r\n")
    assert not emu.device.heater_on
    emu.receive(b"RESET \r\nSTART_1 \r\n")
    assert emu.device.heater_on


def test_watchdog_mode_2_falls_back_to_safe_values():
    clock = ManualClock()
    emu = make_emulator("ika", clock=clock)
    replies = emu.receive(b"OUT_SP_12@30 \r\nOUT_SP_42@100 \r\nOUT_SP_1 80 \r\nSTART_1 \r\nOUT_WD2@20 \r\n")
    assert replies[0] == ("OUT_SP_12@", b"30.0 \r\n") and replies[1] == ("OUT_SP_42@", b"100.0 \r\n")
    clock.t += 25.0
    emu.poll()
    assert emu.device.setpoint_c == 30.0 and emu.device.speed_setpoint_rpm == 100.0
    assert emu.receive(b"IN_SP_1 \r\n")[0][1] == b"30.0 1 \r\n"
