"""A byte-exact Sartorius Entris: SBI commands in, 16- or 22-character lines out, a Scale behind it."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from chembt.capabilities import Scale
from chembt.devices import sbi


class SbiEmulator:
    """Turns received bytes into replies for one balance model.

    ``identifier`` None gives 16-character lines; "N" or "G" gives 22 with that identifier.
    Key lock (ESC O / ESC R) only affects the keypad, so it changes nothing on the wire.
    """

    protocol = "sbi"

    def __init__(
        self,
        device: Scale,
        identifier: str | None = None,
        decimals: int = 2,
        identity: dict | None = None,
        settings=None,
        clock: Callable[[], float] | None = None,
        lock: threading.Lock | None = None,
    ):
        self.device = device
        self.identifier = identifier
        self.decimals = decimals
        self.identity = (
            identity
            or getattr(device, "ident", None)
            or {"model": "BCE224I-1S", "serial": "0000000000", "software": "00-00-00"}
        )
        self.settings = settings or sbi.SETTINGS  # the pty server answers only at this speed
        self.clock = clock or time.monotonic
        self.lock = lock or threading.Lock()
        self.keys_locked = False
        self.model_error: Exception | None = None  # the last exception the device model raised
        self._buffer = bytearray()

    def receive(self, data: bytes, arrives=None) -> list[tuple[str, bytes | None]]:
        """Every complete command -> (name, reply or None); ``arrives(name)`` False loses it."""
        self._buffer += data
        return [
            (name, self.handle(name) if arrives is None or arrives(name) else None)
            for name in sbi.split_commands(self._buffer)
        ]

    def handle(self, name: str) -> bytes | None:
        with self.lock:
            try:
                return self._dispatch(name)
            except Exception as exc:  # the model failed: a device in trouble says nothing
                self.model_error = exc
                return None

    def _dispatch(self, name: str) -> bytes | None:
        if name == "print":
            reading = self.device.read_weight()
            return sbi.format_reading(
                reading.value, reading.unit, reading.stable, reading.status, self.decimals, self.identifier
            )
        if name in ("model", "serial", "software"):
            return sbi.format_text(self.identity[name])
        if name in ("tare", "tare_zero"):
            self.device.tare()
        elif name in ("zero", "restart"):
            getattr(self.device, "zero", self.device.tare)()  # a scale without a zero key tares
        elif name in ("lock", "unlock"):
            self.keys_locked = name == "lock"
        return None

    def poll(self) -> None:
        """A balance has no watchdog."""
