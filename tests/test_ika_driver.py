"""The IKA driver against the emulator over a real pseudo-terminal, with every injected fault,
and the emulator against another group's driver (PyPI ``ika``, the Hein lab's)."""

import threading
import time

import pytest

from chembt.devices import namur
from chembt.devices.emulators import Fault, FaultInjector, start_emulator
from chembt.devices.ika import IkaRetControlVisc
from chembt.devices.settings import SerialSettings
from chembt.errors import DeviceError, InputError

FAST = SerialSettings(baudrate=9600, bytesize=7, parity="E", stopbits=1, timeout_s=0.25)


def eventually(condition, timeout=1.0):
    """Set commands get no reply: wait until the emulator has acted on them."""
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.005)
    return condition()


class ManualClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


@pytest.fixture
def served():
    servers, drivers = [], []

    def make(faults=(), clock=None, **options):
        server = start_emulator("ika", faults=FaultInjector(list(faults)), clock=clock, **options)
        events = []
        driver = IkaRetControlVisc(server.path, settings=FAST, on_event=events.append, watchdog_s=20)
        servers.append(server)
        drivers.append(driver)
        return server, driver, events

    yield make
    for driver in drivers:
        driver.close()
    for server in servers:
        server.stop()
        assert server.error is None


def test_identify_read_and_set(served):
    server, driver, events = served()
    assert driver.identify() == "IKARET 1102"
    assert driver.read_plate_temperature().value == 22.0
    assert driver.read_plate_temperature().unit == "°C"
    driver.set_temperature(60)
    driver.set_stir_speed(400)
    assert driver.read_setpoints() == {"probe_c": 60.0, "plate_c": 25.0, "speed_rpm": 400.0}
    driver.start_heater()
    assert driver.watchdog_armed
    assert eventually(lambda: server.emulator.watchdog_mode == 1 and server.emulator.watchdog_s == 20)
    assert eventually(lambda: server.emulator.device.heater_on)
    driver.stop_heater()
    assert eventually(lambda: not server.emulator.device.heater_on)
    commands = [e["raw"] for e in events if e["kind"] == "device_command"]
    assert "OUT_SP_1 60 \r\n" in commands and "OUT_SP_12@25 \r\n" in commands and "OUT_WD1@20 \r\n" in commands
    assert commands.index("OUT_WD1@20 \r\n") < commands.index("START_1 \r\n")  # armed before heating
    assert all(e["device"] == "hotplate" and "stamp" in e for e in events)


def test_replies_without_the_space_are_read(served):
    _, driver, _ = served(space_before_crlf=False)
    assert driver.read_stir_speed().value == 0.0


def test_weight_uses_the_status_word(served):
    server, driver, _ = served()
    server.emulator.device.put(55.0)
    reading = driver.read_weight()
    assert reading.value == 0.0 and not reading.stable  # 3 s late, and the load is changing
    driver.tare()
    assert eventually(driver.tare_done)


def test_limits_are_refused_before_anything_is_sent(served):
    server, driver, events = served()
    driver.max_temperature_c = 80.0  # a vessel's limit, set by the backend
    with pytest.raises(InputError, match="outside 0..80"):
        driver.set_temperature(120)
    with pytest.raises(InputError, match="stir speed"):
        driver.set_stir_speed(5000)
    assert not [e for e in events if e["kind"] == "device_command"]


def test_dropped_reply_is_retried_once(served):
    _, driver, events = served([Fault("drop", "IN_PV_2")])
    assert driver.read_plate_temperature().value == 22.0
    assert [e["fault"] for e in events if e["kind"] == "device_fault"] == ["timeout"]


def test_two_dropped_replies_name_the_port_and_the_command(served):
    server, driver, _ = served([Fault("drop", "IN_PV_1", count=2)])
    start = time.monotonic()
    with pytest.raises(DeviceError) as caught:
        driver.read_probe_temperature()
    assert time.monotonic() - start < 2.0
    message = str(caught.value)
    assert server.path in message and "'IN_PV_1'" in message and "no reply" in message


def test_garbled_reply_is_retried_then_reported(served):
    _, driver, events = served([Fault("garble", "IN_PV_4"), Fault("garble", "IN_PV_2", count=2)])
    assert driver.read_stir_speed().value == 0.0
    with pytest.raises(DeviceError, match="unreadable reply"):
        driver.read_plate_temperature()
    assert [e["fault"] for e in events if e["kind"] == "device_fault"] == ["garbled"] * 3


def test_late_reply_does_not_confuse_the_next_command(served):
    _, driver, events = served([Fault("late", "IN_PV_2", delay_s=0.4)])
    assert driver.read_plate_temperature().value == 22.0  # the retry's answer
    time.sleep(0.3)  # the late answer arrives now; the next command must not take it
    assert driver.read_stir_speed().value == 0.0
    assert driver.read_plate_temperature().value == 22.0


def test_a_setpoint_that_does_not_read_back_is_written_again(served):
    server, driver, events = served([Fault("lose", "OUT_SP_1")])  # the first write never arrives
    driver.set_temperature(45)
    assert server.emulator.setpoints[namur.PROBE] == 45.0
    sent = [e["command"] for e in events if e["kind"] == "device_command"]
    assert sent == ["OUT_SP_1", "IN_SP_1", "OUT_SP_1", "IN_SP_1"]


def test_a_setpoint_the_device_keeps_refusing_is_an_error(served):
    _, driver, _ = served([Fault("lose", "OUT_SP_4", count=2)])
    with pytest.raises(DeviceError, match="reads back as 0"):
        driver.set_stir_speed(500)


def test_disconnect_mid_run_keeps_the_record_and_the_watchdog_switches_off():
    clock = ManualClock()
    server = start_emulator("ika", faults=FaultInjector([Fault("disconnect", "IN_PV_1", after=2)]), clock=clock)
    events = []
    driver = IkaRetControlVisc(server.path, settings=FAST, on_event=events.append, watchdog_s=20)
    try:
        driver.set_temperature(70)
        driver.start_heater()
        readings = [driver.read_probe_temperature().value for _ in range(2)]
        with pytest.raises(DeviceError, match="connection lost") as caught:
            driver.read_probe_temperature()
        assert server.path in str(caught.value)
        failed = driver.safe_off()  # never raises, even on a dead line: it reports what may still be on
        assert [(f.what, f.port) for f in failed] == [("heating", server.path), ("stirring", server.path)]
        time.sleep(0.1)
        assert server.emulator.device.heater_on  # the commands could not arrive ...
        clock.t += 21.0
        deadline = time.monotonic() + 2.0
        while server.emulator.device.heater_on and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not server.emulator.device.heater_on  # ... but the device's watchdog switched off
        recorded = [e["value"] for e in events if e["kind"] == "device_reading"]
        assert recorded == readings  # everything read up to the fault is in the record
        assert events[-1]["kind"] == "device_fault" or any(e.get("fault") == "disconnected" for e in events)
    finally:
        driver.close()
        server.stop()


def test_keepalive_feeds_the_watchdog(served):
    server, driver, events = served()
    driver.start_stirrer()
    driver._last_command_at -= 10.0  # as if the executive had been quiet for 10 s
    driver.keepalive()
    assert events[-1]["kind"] == "device_reading"


@pytest.mark.parametrize("space_before_crlf", [True, False])
def test_the_hein_lab_ika_package_drives_the_emulator(space_before_crlf):
    magnetic_stirrer = pytest.importorskip("ika.magnetic_stirrer")
    server = start_emulator("ika", space_before_crlf=space_before_crlf)
    try:
        plate = magnetic_stirrer.MagneticStirrer(server.path)
        result = {}

        def talk():  # the package blocks forever on a silent device; keep the test bounded
            result["plate"] = plate.hotplate_sensor_temperature()
            plate.set_target_temperature(50)
            result["target"] = plate.target_temperature()
            plate.set_target_stir_rate(300)
            plate.start_stirring()
            result["speed_target"] = plate.target_stir_rate()
            result["echo"] = plate.set_wd_safety_limit_temperature("30")
            plate.watchdog_mode_1(30)
            plate.start_heating()

        worker = threading.Thread(target=talk, daemon=True)
        worker.start()
        worker.join(10.0)
        assert not worker.is_alive()
        assert result == {"plate": 22.0, "target": 50.0, "speed_target": 300.0, "echo": 30.0}
        assert eventually(lambda: server.emulator.device.heater_on and server.emulator.device.motor_on)
        assert eventually(lambda: server.emulator.watchdog_mode == 1)
        assert server.emulator.safe_values["temperature"] == 30.0
        plate._ser.close()
    finally:
        server.stop()


def test_random_faults_never_yield_a_wrong_reading(served):
    """Soak: with a quarter of the replies dropped, garbled or late, every read is either the
    device's value or a DeviceError naming the port; never a wrong number."""
    server, driver, events = served()
    server.faults = FaultInjector(rates={"drop": 0.1, "garble": 0.1, "late": 0.05}, seed=7, late_s=0.3)
    model = server.emulator.device
    model.plate_c = model.setpoint_c = 41.0  # held at 41 °C
    model.heater_on = True
    good = errors = 0
    for _ in range(40):
        try:
            assert driver.read_plate_temperature().value == 41.0
            good += 1
        except DeviceError as exc:
            assert server.path in str(exc) and "IN_PV_2" in str(exc)
            errors += 1
    assert good >= 30 and good + errors == 40
    assert {kind for _, kind in server.faults.log} == {"drop", "garble", "late"}


def test_a_port_that_echoes_is_not_a_device():
    driver = IkaRetControlVisc("loop://", settings=FAST)  # pyserial's loopback: every command comes back
    with pytest.raises(DeviceError, match="echoed the command back"):
        driver.identify()
    driver.close()


def test_a_watchdog_error_from_an_earlier_session_is_cleared_before_heating(served):
    server, driver, _ = served()
    server.emulator.watchdog_mode, server.emulator.watchdog_tripped = 1, True  # ER 2 from last time
    driver.set_temperature(50)
    driver.start_heater()
    assert eventually(lambda: server.emulator.device.heater_on)
