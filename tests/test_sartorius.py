"""SBI bytes, the Entris emulator, and the driver over a pseudo-terminal with faults."""

import math
import time

import pytest

from chembt.devices import sbi
from chembt.devices.emulators import Fault, FaultInjector, make_emulator, start_emulator
from chembt.devices.sartorius import SartoriusEntris
from chembt.devices.settings import SerialSettings
from chembt.errors import DeviceError


class ManualClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_print_lines_are_16_and_22_characters_byte_exact():
    assert sbi.format_reading(12.34) == b"+    12.34 g  \r\n"
    assert sbi.format_reading(12.34, stable=False) == b"+    12.34    \r\n"
    assert sbi.format_reading(-0.5) == b"-     0.50 g  \r\n"
    assert sbi.format_reading(12.34, identifier="N") == b"N     +    12.34 g  \r\n"
    assert len(sbi.format_reading(199.99, identifier="G")) == 22
    assert sbi.format_reading(math.nan, status="overload") == b"      High    \r\n"
    assert sbi.format_reading(math.nan, status="overload", identifier="N").startswith(b"Stat  ")


@pytest.mark.parametrize(
    "raw, value, unit, stable, status",
    [
        (b"+    12.34 g  \r\n", 12.34, "g", True, "ok"),
        (b"+    12.34    \r\n", 12.34, "", False, "ok"),
        (b"-     3.10 g  \r\n", -3.1, "g", True, "ok"),
        (b"N     +    12.34 g  \r\n", 12.34, "g", True, "ok"),
        (b"      High    \r\n", None, "", False, "overload"),
        (b"       Low    \r\n", None, "", False, "underload"),
        (b"       Err    \r\n", None, "", False, "error"),
        (b"Stat         Err    \r\n", None, "", False, "error"),
    ],
)
def test_print_lines_parse(raw, value, unit, stable, status):
    line = sbi.parse_reading(raw)
    assert (line.unit, line.stable, line.status) == (unit, stable, status)
    assert math.isnan(line.value) if value is None else line.value == pytest.approx(value)


@pytest.mark.parametrize(
    "raw",
    [
        b"+    12.34 g\r\n",
        b"+   1\xa32.34 g  \r\n",
        b"+    12.3? g  \r\n",
        b"*    12.34 g  \r\n",
        b"+    12.34 g  \n\r",
    ],
)
def test_broken_print_lines_are_value_errors(raw):
    with pytest.raises(ValueError):
        sbi.parse_reading(raw)


def test_commands_with_and_without_cr_lf_and_noise():
    buffer = bytearray(b"\x1bP\r\n\x1bT\x1bx1_garbage\x1bx2")
    assert sbi.split_commands(buffer) == ["print", "tare_zero", "model"]
    assert buffer == b"\x1bx2"  # incomplete: kept for the next read
    buffer += b"_\r\n"
    assert sbi.split_commands(buffer) == ["serial"]


def test_emulator_settles_tares_and_reports_states():
    clock = ManualClock()
    emu = make_emulator("sartorius", clock=clock, identifier="N")
    emu.device.put(50.0)
    clock.t += 0.2
    unstable = sbi.parse_reading(emu.receive(b"\x1bP")[0][1])
    assert not unstable.stable and unstable.identifier == "N"
    clock.t += 1.0
    assert emu.receive(b"\x1bP\r\n")[0][1] == b"N     +    50.00 g  \r\n"
    emu.receive(b"\x1bU\r\n")
    assert sbi.parse_reading(emu.receive(b"\x1bP")[0][1]).value == 0.0
    emu.device.put(500.0)
    clock.t += 2.0
    assert sbi.parse_reading(emu.receive(b"\x1bP")[0][1]).status == "overload"
    emu.device.pan_on = False
    assert sbi.parse_reading(emu.receive(b"\x1bP")[0][1]).status == "underload"


FAST = SerialSettings(baudrate=9600, bytesize=8, parity="N", stopbits=1, timeout_s=0.25)


@pytest.fixture
def balance():
    made = []

    def make(faults=(), **options):
        server = start_emulator("sartorius", faults=FaultInjector(list(faults)), **options)
        events = []
        driver = SartoriusEntris(server.path, settings=FAST, on_event=events.append)
        made.append((server, driver))
        return server, driver, events

    yield make
    for server, driver in made:
        driver.close()
        server.stop()
        assert server.error is None


def test_driver_identifies_reads_and_tares(balance):
    server, driver, events = balance()
    assert driver.identity() == {"model": "BCE224I-1S", "serial": "0039201234", "software": "00-38-02"}
    server.emulator.device.put(20.0)
    assert not driver.read().stable
    time.sleep(1.05)
    reading = driver.read()
    assert (reading.value, reading.unit, reading.stable, reading.status) == (20.0, "g", True, "ok")
    driver.tare()
    deadline = time.monotonic() + 1.0
    while driver.read().value != 0.0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert driver.read().value == 0.0
    assert [e["raw"] for e in events if e["kind"] == "device_command"][0] == "\x1bx1_\r\n"


def test_driver_reports_overload_as_a_status_not_a_number(balance):
    server, driver, _ = balance()
    server.emulator.device.put(1000.0)
    time.sleep(1.05)
    reading = driver.read()
    assert reading.status == "overload" and not reading.stable and math.isnan(reading.value)


def test_driver_faults(balance):
    server, driver, events = balance([Fault("garble", "print"), Fault("drop", "model", count=2)])
    assert driver.read().status == "ok"  # garbled once, read again
    with pytest.raises(DeviceError) as caught:
        driver.identity()
    assert server.path in str(caught.value) and "ESC x1_" in str(caught.value)
    assert [e["fault"] for e in events if e["kind"] == "device_fault"] == ["garbled", "timeout", "timeout"]


def test_driver_disconnect(balance):
    server, driver, events = balance([Fault("disconnect", "print", after=1)])
    first = driver.read()
    with pytest.raises(DeviceError, match="connection lost"):
        driver.read()
    assert [e["value"] for e in events if e["kind"] == "device_reading"] == [first.value]


def test_a_port_that_does_not_exist_is_named():
    with pytest.raises(DeviceError, match="/dev/nonexistent-balance"):
        SartoriusEntris("/dev/nonexistent-balance")


def test_port_settings_are_configurable_and_a_wrong_speed_gets_silence():
    at_19200 = SerialSettings(baudrate=19200, bytesize=7, parity="O", stopbits=1, timeout_s=0.2)
    server = start_emulator("sartorius", settings=at_19200)
    try:
        right = SartoriusEntris(server.path, settings=at_19200)
        assert right.read().status == "ok"
        right.close()
        wrong = SartoriusEntris(server.path, settings=SerialSettings(9600, 7, "O", 1, timeout_s=0.2))
        with pytest.raises(DeviceError, match=f"{server.path}: no reply"):
            wrong.read()
        wrong.close()
        assert server.noise == 2 and server.client_baud == 9600
    finally:
        server.stop()
