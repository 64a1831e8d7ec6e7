"""driver -> serial -> emulator -> device twin: what the simulator's serial option runs.

The twins here are chembt.testing's fakes (any object implementing the base device
classes will do); the watchdog runs on the twin's own clock.
"""

import time

from chembt.devices.emulators import serve_over_serial
from chembt.devices.ika import IkaRetControlVisc
from chembt.devices.sartorius import SartoriusEntris
from chembt.devices.settings import SerialSettings
from chembt.testing.fakes import FakeBalance, FakeClock, FakeHotplate

FAST_IKA = SerialSettings(9600, 7, "E", 1, timeout_s=0.25)
FAST_SBI = SerialSettings(9600, 7, "O", 1, timeout_s=0.25)


def test_hotplate_twin_through_the_driver():
    clock = FakeClock()
    twin = FakeHotplate(clock)
    port, stop = serve_over_serial(twin)
    driver = IkaRetControlVisc(port, settings=FAST_IKA, clock=clock, watchdog_s=20)
    try:
        driver.set_temperature(80)
        driver.set_stir_speed(250)
        driver.start_heater()
        driver.start_stirrer()
        for second in range(1, 61):
            clock.t += 1.0
            twin.step(1.0)
            if second % 10 == 0:
                driver.read_plate_temperature()  # talking within the watchdog time keeps it quiet
        reading = driver.read_probe_temperature()
        assert reading.value == round(twin.temperature, 1) and reading.value > 60
        assert reading.stamp == clock.t  # stamped on the run's clock
        assert driver.read_stir_speed().value == 250.0
        assert (twin.setpoint, twin.speed_setpoint, twin.heating, twin.stirring) == (80.0, 250.0, True, True)
        # the twin's clock runs the device watchdog: 21 simulated seconds of silence
        clock.t += 21.0
        deadline = time.monotonic() + 1.0
        while twin.heating and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not twin.heating and not twin.stirring
    finally:
        driver.close()
        stop()


def test_a_failing_twin_makes_a_silent_device():
    clock = FakeClock()
    twin = FakeHotplate(clock)
    port, stop = serve_over_serial(twin)
    driver = IkaRetControlVisc(port, settings=FAST_IKA, clock=clock)
    try:
        twin.fail_reads = True
        try:
            driver.read_plate_temperature()
        except Exception as exc:
            assert port in str(exc) and "IN_PV_2" in str(exc)
        else:
            raise AssertionError("a twin that cannot read must not produce a reading")
        twin.fail_reads = False
        assert driver.read_plate_temperature().value == 22.0  # the server kept serving
    finally:
        driver.close()
        stop()


def test_balance_twin_through_the_driver():
    clock = FakeClock()
    twin = FakeBalance(clock)
    port, stop = serve_over_serial(twin, identifier="N")
    driver = SartoriusEntris(port, settings=FAST_SBI, clock=clock)
    try:
        twin.weight = 42.42
        reading = driver.read()
        assert (reading.value, reading.stable) == (42.42, True)
        driver.tare()
        time.sleep(0.05)
        assert not driver.read().stable  # the twin settles for a second after a tare
        clock.t += 1.5
        assert driver.read().value == 0.0
    finally:
        driver.close()
        stop()
