"""Serve an emulator on a pseudo-terminal, so a driver opens a real serial port path.

One thread reads the master side, feeds the emulator, and writes its replies through the
fault injector. After an injected disconnect the line is cut (the master closed: the
driver's next read or write fails as with a pulled cable), but the emulated device stays
powered, so its watchdog still runs.
"""

from __future__ import annotations

import os
import select
import termios
import threading
import time
import tty
from typing import cast

from chembt.capabilities import Scale, TemperatureController
from chembt.devices.emulators.faults import FaultInjector
from chembt.devices.emulators.ika import NamurDevice, NamurEmulator
from chembt.devices.emulators.sartorius import SbiEmulator

_BAUDS = {
    getattr(termios, f"B{rate}"): rate
    for rate in (150, 300, 600, 1200, 1800, 2400, 4800, 9600, 19200, 38400, 57600, 115200)
    if hasattr(termios, f"B{rate}")
}


class PtyServer:
    """``PtyServer(emulator).start()`` -> the slave's path (``/dev/pts/N``); ``stop()`` ends it."""

    def __init__(self, emulator, faults: FaultInjector | None = None, poll_s: float = 0.01, on_traffic=None):
        self.emulator = emulator
        self.faults = faults or FaultInjector()
        self.poll_s = poll_s
        self.on_traffic = on_traffic  # (direction "rx"/"tx", bytes) for recordings
        self.path: str | None = None
        self.connected = False
        self.commands = 0
        self.client_baud: int | None = None  # the speed the last client opened the port at
        self.noise = 0  # reads heard at a speed other than the device's
        self._master = self._slave = -1
        self._pending: list[tuple[float, bytes]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    def start(self) -> str:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF translation: bytes pass as they are
        tty.setraw(self._master)
        self.path = os.ttyname(self._slave)
        self.connected = True
        self._thread = threading.Thread(target=self._serve, name=f"emulator {self.path}", daemon=True)
        self._thread.start()
        return self.path

    def _serve(self) -> None:
        try:
            while not self._stop.is_set():
                if self.connected:
                    self._exchange()
                else:
                    time.sleep(self.poll_s)
                self.emulator.poll()
        except BaseException as exc:  # keep it for the test or CLI that owns the server
            self.error = exc

    def _note_and_unpin_speed(self) -> None:
        """Note the speed a client set, then set the line's nominal speed back to 50 baud.

        A pty ignores data bits and parity, and tcsetattr fails (EINVAL) when none of the
        requested changes can be applied: a client reopening at 7E1 and the speed the line
        already has would be refused. A pty's speed means nothing to the data, so it is
        parked at 50 baud (which no lab device uses) after the client has set it: every
        open then changes it, and the client's speed is known (``client_baud``), so a
        driver at the wrong speed gets what a real device gives it: nothing.
        """
        try:
            attrs = termios.tcgetattr(self._slave)
            if attrs[4] != termios.B50:
                self.client_baud = _BAUDS.get(attrs[4])
                attrs[2] = (attrs[2] & ~termios.CBAUD) | termios.B50
                attrs[4] = attrs[5] = termios.B50
                termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        except (termios.error, OSError):
            pass

    def _speed_matches(self) -> bool:
        expected = getattr(getattr(self.emulator, "settings", None), "baudrate", None)
        return expected is None or self.client_baud is None or self.client_baud == expected

    def _exchange(self) -> None:
        ready, _, _ = select.select([self._master], [], [], self.poll_s)
        self._note_and_unpin_speed()
        if ready:
            try:
                data = os.read(self._master, 4096)
            except OSError:
                data = b""
            if data and not self._speed_matches():
                self.noise += 1  # bytes at the wrong speed: the device hears noise and says nothing
                self._traffic("rx", data)
            elif data:
                self._traffic("rx", data)
                for command, reply in self.emulator.receive(data, self.faults.arrives):
                    self.commands += 1
                    decision = self.faults.decide(command, reply)
                    if decision.disconnect:
                        self.disconnect()
                        return
                    if decision.reply is not None:
                        self._pending.append((time.monotonic() + decision.delay_s, decision.reply))
        now = time.monotonic()
        due = [item for item in self._pending if item[0] <= now]
        if due:
            self._pending = [item for item in self._pending if item[0] > now]
            for _, reply in sorted(due, key=lambda item: item[0]):
                try:
                    os.write(self._master, reply)
                    self._traffic("tx", reply)
                except OSError:
                    pass
        self._note_and_unpin_speed()

    def _traffic(self, direction: str, data: bytes) -> None:
        if self.on_traffic is not None:
            self.on_traffic(direction, data)

    def disconnect(self) -> None:
        """Cut the line: the driver side sees a dead port from now on."""
        self.connected = False
        self._pending.clear()
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = -1

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self.connected:
            self.disconnect()


def serve_over_serial(device, faults: FaultInjector | None = None, clock=None, lock=None, **options):
    """Serve ``device`` (a standalone model or the simulator's twin) on a new pseudo-terminal
    with the matching protocol: NAMUR for a temperature controller, SBI for a scale on its
    own; returns ``(port_path, stop)``.

    ``clock`` (a callable or a base.Clock) times the watchdog; by default the device's own
    ``clock`` when it has one, else wall time. ``lock`` is held while the emulator calls the
    device: pass the one the simulator holds while it steps. Without ``settings`` the
    emulator answers at whatever speed the driver opened the port. The IKA's watchdog
    runs on ``clock``: a driver that is silent for its time (30 s by default) sees the
    heater switched off, so a backend calls the driver's ``keepalive()`` in its step.
    """
    if clock is None:
        clock = getattr(device, "clock", None)
    if clock is not None and hasattr(clock, "now"):
        clock = clock.now
    if clock is not None and not callable(clock):
        clock = None
    emulator: NamurEmulator | SbiEmulator
    if isinstance(device, TemperatureController):
        # NamurDevice is not runtime-checkable: a temperature controller served over NAMUR is a RET
        # control-visc (model or twin), also a stirrer and a scale
        emulator = NamurEmulator(cast(NamurDevice, device), clock=clock, lock=lock, **options)
    elif isinstance(device, Scale):
        emulator = SbiEmulator(device, clock=clock, lock=lock, **options)
    else:
        raise TypeError(f"serve_over_serial needs a TemperatureController or a Scale, not {type(device).__name__}")
    if "settings" not in options:
        emulator.settings = None  # answer at any speed: the layout's serial settings rule the driver
    server = PtyServer(emulator, faults)
    return server.start(), server.stop
