"""One serial port as a lab driver needs it: timeouts, one retry, clear errors, an event trail.

Lab devices are silent on commands they do not take and a cable can be pulled at any
time, so no read may wait for ever: every reply is awaited for ``timeout_s``, a missing or
unreadable reply is asked for once more, and then a :class:`~chembt.errors.DeviceError`
names the device, the port and the command. Every command sent and every reply received
goes to ``emit`` so the run record keeps everything read up to a fault.
"""

from __future__ import annotations

import termios
import threading
import time
from collections.abc import Callable

import serial

from chembt.capabilities.protocols import Emitter
from chembt.devices.settings import SerialSettings
from chembt.errors import DeviceError

_PARITIES = {
    "N": serial.PARITY_NONE,
    "E": serial.PARITY_EVEN,
    "O": serial.PARITY_ODD,
    "M": serial.PARITY_MARK,
    "S": serial.PARITY_SPACE,
}
# what a dead port raises: pyserial's own error, the OS's, or termios' (a flush on a cut pty)
_LINK_ERRORS = (serial.SerialException, OSError, termios.error)
_POLL_S = 0.005  # how long one low-level read may block while a reply is awaited


def serial_options(settings: SerialSettings) -> dict:
    """pyserial keyword arguments for ``settings``; a bad setting is a clear error."""
    parity = _PARITIES.get(str(settings.parity).upper()[:1])
    if parity is None:
        raise DeviceError(f"parity {settings.parity!r} is not one of N, E, O, M, S")
    if settings.bytesize not in (5, 6, 7, 8):
        raise DeviceError(f"bytesize {settings.bytesize!r} is not 5, 6, 7 or 8")
    if settings.stopbits not in (1, 1.5, 2):
        raise DeviceError(f"stopbits {settings.stopbits!r} is not 1, 1.5 or 2")
    return {
        "baudrate": int(settings.baudrate),
        "bytesize": int(settings.bytesize),
        "parity": parity,
        "stopbits": settings.stopbits,
    }


class SerialLink:
    """A request/reply channel on one port, shared by the NAMUR and SBI drivers."""

    def __init__(
        self,
        port: str,
        settings: SerialSettings,
        device: str,
        emit: Callable[..., None],
        retries: int = 1,
        serial_factory: Callable[..., serial.SerialBase] = serial.serial_for_url,
    ):
        self.port = port
        self.settings = settings
        self.device = device
        self.timeout_s = float(settings.timeout_s)
        self.retries = retries
        self._emit = emit
        self.lock = threading.RLock()  # one exchange at a time (a poller thread may share the port)
        try:
            self._serial = serial_factory(
                port, timeout=_POLL_S, write_timeout=max(1.0, self.timeout_s), **serial_options(settings)
            )
        except (*_LINK_ERRORS, ValueError) as exc:
            raise DeviceError(f"{device}: cannot open serial port {port}: {exc}") from None

    # --- low level -------------------------------------------------------------------

    def render(self, raw: bytes) -> str:
        """How the event trail shows bytes on the wire (text protocols: as text)."""
        return raw.decode("ascii", "replace")

    def frame(self, buffer: bytearray, terminator: bytes) -> bytes | None:
        """The first complete reply in ``buffer`` (up to and including ``terminator``), or None."""
        end = buffer.find(terminator)
        return bytes(buffer[: end + len(terminator)]) if end >= 0 else None

    def _lost(self, command: str, exc: Exception) -> DeviceError:
        self._emit("device_fault", port=self.port, command=command, fault="disconnected", message=str(exc))
        return DeviceError(f"{self.device} on {self.port}: connection lost while sending {command!r} ({exc})")

    def send(self, payload: bytes, command: str) -> None:
        """Write one command (stale input is dropped first so replies cannot be mixed up)."""
        with self.lock:
            try:
                self._serial.reset_input_buffer()
                self._serial.write(payload)
                self._serial.flush()
            except _LINK_ERRORS as exc:
                raise self._lost(command, exc) from None
        self._emit("device_command", port=self.port, command=command, raw=self.render(payload))

    def receive(self, command: str, terminator: bytes = b"\n", timeout_s: float | None = None) -> bytes | None:
        """Bytes up to and including ``terminator``, or None when nothing complete came in time."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        buffer = bytearray()
        while True:
            try:
                chunk = self._serial.read(max(1, self._serial.in_waiting))
            except _LINK_ERRORS as exc:
                raise self._lost(command, exc) from None
            if chunk:
                buffer += chunk
                raw = self.frame(buffer, terminator)
                if raw is not None:
                    self._emit("device_reply", port=self.port, command=command, raw=self.render(raw))
                    return raw
            elif time.monotonic() >= deadline:
                if buffer:
                    self._emit(
                        "device_reply", port=self.port, command=command, raw=self.render(bytes(buffer)), complete=False
                    )
                return None

    def transact(self, payload: bytes, command: str, parse: Callable[[bytes], object], terminator: bytes = b"\n"):
        """Send, await the reply and parse it; one retry on silence or garbage, then DeviceError.

        A retry is safe here because every transaction that uses it only reads (or sets a
        value and reads the same value back).
        """
        with self.lock:
            return self._transact(payload, command, parse, terminator)

    def _transact(self, payload: bytes, command: str, parse, terminator: bytes):
        problem = ""
        for attempt in range(1 + self.retries):
            self.send(payload, command)
            raw = self.receive(command, terminator)
            if raw is None:
                problem = f"no reply within {self.timeout_s:g} s"
                self._emit("device_fault", port=self.port, command=command, fault="timeout", attempt=attempt + 1)
                continue
            try:
                return parse(raw)
            except ValueError as exc:
                problem = f"unreadable reply {raw!r} ({exc})"
                self._emit(
                    "device_fault",
                    port=self.port,
                    command=command,
                    fault="garbled",
                    attempt=attempt + 1,
                    raw=raw.decode("ascii", "replace"),
                )
        raise DeviceError(f"{self.device} on {self.port}: {problem} to {command!r} (tried {1 + self.retries} times)")

    def close(self) -> None:
        try:
            self._serial.close()
        except _LINK_ERRORS:  # closing a port that is already gone
            pass


class SerialDriver(Emitter):
    """What the device drivers share: a port opened as a :class:`SerialLink`, and every
    event stamped on the run's clock (``clock``; wall time since opening without one).

    Mixed in before the device class (``class X(SerialDriver, Hotplate)``), whose
    ``_emit`` sends the event to ``on_event``.
    """

    def _open(
        self, port: str, settings: SerialSettings, label: str, clock=None, on_event=None, serial_factory=None
    ) -> None:
        self.port = port
        self.on_event = on_event
        self._clock = clock
        self._t0 = time.monotonic()
        options = {} if serial_factory is None else {"serial_factory": serial_factory}
        self.link = SerialLink(port, settings, label, self._emit, **options)

    def _now(self) -> float:
        return self._clock.now() if self._clock is not None else time.monotonic() - self._t0

    def _emit(self, kind: str, **fields) -> None:
        super()._emit(kind, stamp=self._now(), **fields)

    def close(self) -> None:
        self.link.close()
