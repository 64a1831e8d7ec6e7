"""Polled devices: reads return at once with the latest reading; faults surface as errors; events
reach the record only when drained on the run's thread."""

import time

import pytest

from chembt.devices.emulators import Fault, FaultInjector, start_emulator
from chembt.devices.ika import IkaRetControlVisc
from chembt.devices.polled import PolledBalance, PolledHotplate
from chembt.devices.sartorius import SartoriusEntris
from chembt.devices.settings import SerialSettings
from chembt.errors import DeviceError

FAST = SerialSettings(9600, 7, "E", 1, timeout_s=0.2)


def wait_for(condition, timeout=2.0):
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


def test_polled_hotplate_reads_at_once_and_follows_the_device():
    server = start_emulator("ika")
    plate = PolledHotplate(IkaRetControlVisc(server.path, settings=FAST), period_s=0.05)
    sink = []
    plate.on_event = sink.append
    try:
        first = plate.read_plate_temperature()
        start = time.perf_counter()
        for _ in range(100):
            plate.read_weight()
        assert (time.perf_counter() - start) / 100 < 0.002  # no serial exchange per read
        server.emulator.device.plate_c = 55.0  # the plate warms (the model's state, as heat would)
        assert wait_for(lambda: plate.read_plate_temperature().value == 55.0)
        assert plate.read_plate_temperature().stamp > first.stamp
        plate.set_temperature(70)  # commands go straight through, under the port's lock
        assert server.emulator.setpoints[1] == 70.0
        assert sink == []  # nothing reaches the record from the poller's thread ...
        plate.drain_events()  # ... until the run's thread drains the queue
        kinds = {e["kind"] for e in sink}
        assert {"device_command", "device_reply", "device_reading"} <= kinds
    finally:
        plate.close()
        server.stop()


def test_a_dead_port_makes_every_read_an_error():
    server = start_emulator("sartorius", faults=FaultInjector([Fault("disconnect", "print", after=2)]))
    balance = PolledBalance(SartoriusEntris(server.path, settings=FAST), period_s=0.05)
    try:
        assert balance.read().status == "ok"
        assert wait_for(lambda: server.connected is False)
        time.sleep(0.1)
        with pytest.raises(DeviceError, match="connection lost"):
            balance.read()
    finally:
        balance.close()
        server.stop()
