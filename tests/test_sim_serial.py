"""The simulator's devices through the real drivers, a pseudo-terminal and the byte-exact emulators."""

import time

import pytest

from chembt.resources import tree_file
from chembt.sim import SimBackend


def tick(backend, seconds):
    """Step at the control period as the executive does; the emulator reads the line between steps."""
    for _ in range(int(round(seconds / 0.01))):
        backend.step(0.01)
        time.sleep(0)


def applied(backend, done, wall_s=20.0):
    """Tick until the emulator's thread has acted on the line: the OS may run it late on a loaded machine."""
    deadline = time.monotonic() + wall_s
    while not done(backend._twins["hotplate"]):
        assert time.monotonic() < deadline, "the emulator did not act on the commands"
        tick(backend, 0.01)


@pytest.fixture(scope="module")
def serial_backend():
    pytest.importorskip("chembt.devices.emulators.pty")
    backend = SimBackend(tree_file("labs/paper_lab.yaml"), seed=2, devices_over_serial=True)
    yield backend
    backend.close()


def test_devices_are_the_real_drivers_talking_to_the_twins(serial_backend):
    from chembt.devices.ika import IkaRetControlVisc
    from chembt.devices.sartorius import SartoriusEntris

    b = serial_backend
    assert isinstance(b.devices["hotplate"], IkaRetControlVisc)
    assert isinstance(b.devices["balance"], SartoriusEntris)
    b.step(2.0)
    weight = b.devices["balance"].read()
    assert weight.value == pytest.approx(b.truth.true_load_g("balance"), abs=0.03)
    assert b.devices["hotplate"].read_weight().value == pytest.approx(b.truth.true_load_g("hotplate"), abs=1.5)


def test_commands_over_the_wire_drive_the_simulated_physics(serial_backend):
    b = serial_backend
    hotplate = b.devices["hotplate"]
    hotplate.set_stir_speed(400)
    hotplate.start_stirrer()
    hotplate.set_temperature(45)
    hotplate.start_heater()
    tick(b, 0.3)  # the commands travel the line
    applied(b, lambda twin: twin.heating and twin.stirring)
    b.step(3.7)
    assert b.truth.stir_rpm("hotplate") == pytest.approx(400.0)
    assert hotplate.read_stir_speed().value == pytest.approx(400.0, abs=10)
    assert b.truth.temperatures()["plates"]["hotplate"] > b.parameters["thermal"]["ambient_c"] + 1.0
    b.safe_stop()
    tick(b, 0.3)
    applied(b, lambda twin: not twin.heating and not twin.stirring)
    twin = b._twins["hotplate"]
    assert not twin.heating and not twin.stirring
