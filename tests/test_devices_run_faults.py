"""Injected faults in a whole run: the heat skill through the executive, the IKA driver over a
pty, the emulator with its standalone model, all on one simulated clock.

A fault that a retry fixes lets the run finish; one that it cannot aborts the run safely
(exit 4, a message naming the port and the command), the record keeps every reading up to
the fault, and the device's own watchdog switches the heater off once the link is dead.
"""

import time

import pytest

from chembt.bt.record import read_events
from chembt.bt.skill import SkillContext
from chembt.devices.emulators import Fault, FaultInjector, start_emulator
from chembt.devices.emulators.models import StandaloneHotplate
from chembt.devices.ika import IkaRetControlVisc
from chembt.devices.settings import SerialSettings
from chembt.testing.fakes import FakeBackend
from chembt.testing.runner import run_skill

FAST = SerialSettings(9600, 7, "E", 1, timeout_s=0.2)


@pytest.fixture
def rig():
    made = []

    def make(*faults):
        backend = FakeBackend()
        model = StandaloneHotplate(clock=backend.clock.now, plate_tau_s=10.0, probe_tau_s=15.0, max_ramp_c_per_s=5.0)
        server = start_emulator("ika", device=model, faults=FaultInjector(list(faults)), clock=backend.clock.now)
        driver = IkaRetControlVisc(server.path, settings=FAST, clock=backend.clock, watchdog_s=30)
        backend.devices["hotplate"] = driver
        made.append((server, driver))
        return backend, server, model

    yield make
    for server, driver in made:
        driver.close()
        server.stop()


def heat(backend, tmp_path):
    return run_skill(
        SkillContext(backend=backend),
        "heat",
        {"temperature_c": 40.0, "tolerance": 1.0, "timeout": 600.0},
        record_dir=tmp_path,
    )


def test_a_dropped_reply_is_retried_and_the_run_finishes(rig, tmp_path):
    backend, server, model = rig(Fault("drop", "IN_PV_1", after=5))
    run = heat(backend, tmp_path)
    assert run.outcome.outcome == "done", run.outcome.reason
    assert abs(model.probe_c - 40.0) <= 1.5  # heated through the driver, on the run's clock
    faults = [e for e in read_events(tmp_path) if e.get("kind") == "device_fault"]
    assert [f["fault"] for f in faults] == ["timeout"] and faults[0]["command"] == "IN_PV_1"


@pytest.mark.parametrize(
    "fault, message",
    [
        (Fault("disconnect", "IN_PV_1", after=8), "connection lost while sending 'IN_PV_1'"),
        (Fault("garble", "IN_PV_1", after=8, count=2), "unreadable reply"),
        (Fault("drop", "IN_PV_1", after=8, count=2), "no reply within 0.2 s to 'IN_PV_1'"),
    ],
)
def test_a_fault_a_retry_cannot_fix_aborts_safely_and_keeps_the_record(rig, tmp_path, fault, message):
    backend, server, model = rig(fault)
    run = heat(backend, tmp_path)
    assert run.outcome.outcome == "aborted" and run.outcome.exit_code == 4
    assert message in run.outcome.reason and server.path in run.outcome.reason
    assert backend.safe_stops == 1
    events = read_events(tmp_path)
    probe = [e for e in events if e.get("kind") == "device_reading" and e.get("quantity") == "probe_temperature"]
    assert len(probe) == 8  # every reading before the fault is in the record
    assert all(e["device"] == "hotplate" for e in probe) and probe[-1]["value"] > probe[0]["value"]  # heating
    if fault.kind == "disconnect":
        assert model.heater_on  # the safe stop's commands could not reach the device ...
        backend.clock.t += 31.0  # ... but its watchdog (30 s) does, on the same clock
        deadline = time.monotonic() + 2.0
        while model.heater_on and time.monotonic() < deadline:
            time.sleep(0.01)
    else:
        deadline = time.monotonic() + 1.0
        while model.heater_on and time.monotonic() < deadline:
            time.sleep(0.01)
    assert not model.heater_on and not model.motor_on
