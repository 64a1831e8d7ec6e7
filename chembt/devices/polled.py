"""Readings polled in the background, so that a skill's read returns at once on real hardware.

At 9600 baud one NAMUR exchange takes about 25 ms and a weight with its status word about
50 ms, while the executive ticks every 10 ms and skills must never block. A poller thread
keeps the latest reading of every quantity; ``read_*`` returns it at once, stamped when it
was read (so its age is honest), or raises the error of the last poll (a dead port stays
an error until a poll succeeds). Commands go straight to the device under the port's lock.
The regular polling also feeds the IKA's watchdog.

Events from the poller thread are queued and handed to the run record on the caller's
thread by :meth:`drain_events`, which the real backend calls in ``step``.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

from chembt.capabilities import Device, EventSink, Reading, Scale, Stirrer, TemperatureController
from chembt.errors import ChembtError


class Poller:
    """Calls each of ``reads`` every ``period_s`` on a thread and keeps the latest result."""

    def __init__(self, name: str, reads: dict[str, Callable[[], Reading]], period_s: float):
        self.reads = reads
        self.period_s = period_s
        self._latest: dict[str, Reading | ChembtError] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"poller {name}", daemon=True)
        self._thread.start()

    def _poll_once(self) -> None:
        for quantity, read in self.reads.items():
            if self._stop.is_set():
                return
            try:
                result: Reading | ChembtError = read()
            except ChembtError as exc:
                result = exc
            with self._lock:
                self._latest[quantity] = result

    def _run(self) -> None:
        while not self._stop.is_set():
            self._poll_once()
            self._stop.wait(self.period_s)

    def latest(self, quantity: str) -> Reading:
        """The newest reading; before the first poll has one, read it now (once)."""
        with self._lock:
            result = self._latest.get(quantity)
        if result is None:
            try:
                result = self.reads[quantity]()
            except ChembtError as exc:
                result = exc
        if isinstance(result, ChembtError):
            raise result
        return result

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


class _Polled:
    """What both polled devices share: the wrapped driver, its poller and the event queue."""

    def _start(self, driver, reads: dict[str, Callable[[], Reading]], period_s: float) -> None:
        self.driver = driver
        self.device_id = driver.device_id
        self.port = driver.port
        self.label = driver.label
        self.resolution_g = driver.resolution_g
        self.profile = driver.profile
        self.on_event: EventSink | None = None
        self._events: queue.SimpleQueue = queue.SimpleQueue()
        driver.on_event = self._events.put
        self.poller = Poller(driver.device_id, reads, period_s)

    def drain_events(self) -> None:
        """Hand every queued command and reading to ``on_event`` (call on the run's thread)."""
        while True:
            try:
                event = self._events.get_nowait()
            except queue.Empty:
                return
            if self.on_event is not None:
                self.on_event(event)

    def identify(self) -> str:
        return self.driver.identify()

    def tare(self) -> None:
        self.driver.tare()

    def close(self) -> None:
        self.poller.stop()
        self.drain_events()
        self.driver.close()


class PolledHotplate(_Polled, Device, TemperatureController, Stirrer, Scale):
    """An IKA driver whose temperatures, speed and weight are polled every ``period_s``."""

    def __init__(self, driver, period_s: float = 0.5):
        self._start(
            driver,
            {
                "plate": driver.read_plate_temperature,
                "probe": driver.read_probe_temperature,
                "speed": driver.read_stir_speed,
                "weight": driver.read_weight,
            },
            period_s,
        )

    @property
    def max_temperature_c(self) -> float:  # type: ignore[override]  # read through to the driver; nothing assigns it on the wrapper
        return self.driver.max_temperature_c

    def set_temperature(self, celsius: float) -> None:
        self.driver.set_temperature(celsius)

    def start_heater(self) -> None:
        self.driver.start_heater()

    def stop_heater(self) -> None:
        self.driver.stop_heater()

    def set_stir_speed(self, rpm: float) -> None:
        self.driver.set_stir_speed(rpm)

    def start_stirrer(self) -> None:
        self.driver.start_stirrer()

    def stop_stirrer(self) -> None:
        self.driver.stop_stirrer()

    def keepalive(self) -> None:
        """Polling talks to the device every period; this covers a poller that is failing."""
        self.driver.keepalive()

    def read_plate_temperature(self) -> Reading:
        return self.poller.latest("plate")

    def read_probe_temperature(self) -> Reading:
        return self.poller.latest("probe")

    def read_stir_speed(self) -> Reading:
        return self.poller.latest("speed")

    def read_weight(self) -> Reading:
        return self.poller.latest("weight")


class PolledBalance(_Polled, Device, Scale):
    """A Sartorius driver whose print line is polled every ``period_s``."""

    def __init__(self, driver, period_s: float = 0.2):
        self._start(driver, {"weight": driver.read}, period_s)

    def read(self) -> Reading:
        return self.poller.latest("weight")

    def read_weight(self) -> Reading:
        return self.read()

    def zero(self) -> None:
        self.driver.zero()
