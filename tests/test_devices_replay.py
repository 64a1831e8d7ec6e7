"""The drivers against recorded serial traffic (tests/fixtures/serial/): byte-exact regressions.

The recordings were made with the emulators (``chembt emulate --record``), not with a real
device; they pin down every byte the drivers send and how they read what comes back.
Re-record with ``python3 tests/test_devices_replay.py`` after a deliberate protocol change.
"""

import json
import sys
import time
from pathlib import Path

import pytest

from chembt.devices.ika import IkaRetControlVisc
from chembt.devices.replay import ReplayMismatch, ReplaySerial, load_recording, replay_factory
from chembt.devices.sartorius import SartoriusEntris
from chembt.devices.settings import SerialSettings

FIXTURES = Path(__file__).parent / "fixtures" / "serial"
SETTINGS = SerialSettings(9600, 7, "E", 1, timeout_s=0.3)


def ika_session(driver):
    """Identify, read, set with read-back, arm the watchdog, heat, weigh, stop."""
    out = {"identity": driver.identify(), "plate": driver.read_plate_temperature().value}
    driver.set_temperature(60)
    driver.set_stir_speed(300)
    driver.start_heater()
    driver.start_stirrer()
    out["speed_target"] = driver.read_setpoints()["speed_rpm"]
    out["weight"] = driver.read_weight().value
    driver.stop_heater()
    driver.stop_stirrer()
    return out


def sartorius_session(driver):
    out = {"identity": driver.identity(), "weight": driver.read().value}
    driver.tare()
    out["after_tare"] = driver.read().value
    return out


SESSIONS = {
    "ika_session.jsonl": (IkaRetControlVisc, ika_session, {}),
    "sartorius_22char_session.jsonl": (SartoriusEntris, sartorius_session, {"identifier": "N"}),
}


@pytest.mark.parametrize("name", sorted(SESSIONS))
def test_driver_replays_the_recording_byte_for_byte(name):
    cls, session, _ = SESSIONS[name]
    header = json.loads((FIXTURES / name).read_text().splitlines()[0])
    factory = replay_factory(FIXTURES / name)
    driver = cls("replay", settings=SETTINGS, serial_factory=factory)
    assert session(driver) == header["results"]
    assert factory.port.finished()


def test_a_wrong_byte_fails_at_once():
    port = ReplaySerial(load_recording(FIXTURES / "ika_session.jsonl"))
    with pytest.raises(ReplayMismatch, match="IN_NAME"):
        port.write(b"IN_NAME\r\n")  # the space before CR LF is missing


def record(name):
    """Run the session against the emulator and write the fixture (header: source and results)."""
    from chembt.devices.emulators import start_emulator

    cls, session, options = SESSIONS[name]
    traffic = []
    server = start_emulator(
        "ika" if cls is IkaRetControlVisc else "sartorius",
        on_traffic=lambda direction, data: traffic.append((direction, data)),
        **options,
    )
    server.emulator.device.put(37.5 if cls is SartoriusEntris else 120.0)
    time.sleep(3.5 if cls is IkaRetControlVisc else 1.2)  # let the scale see the load
    driver = cls(server.path, settings=SETTINGS)
    results = session(driver)
    time.sleep(0.1)
    driver.close()
    server.stop()
    lines = [json.dumps({"source": "chembt emulator (not a real device)", "results": results})]
    lines += [json.dumps({"dir": d, "data": b.decode("latin-1")}) for d, b in traffic]
    (FIXTURES / name).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    for fixture in sys.argv[1:] or SESSIONS:
        record(fixture)
