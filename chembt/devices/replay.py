"""Recorded serial traffic, played back to a driver byte by byte (PyLabRobot's way of testing drivers).

A recording is JSON lines as ``chembt emulate --record`` writes them: ``{"t", "dir": "rx" |
"tx", "data"}`` with the bytes as latin-1 text; "rx" is what the device received, "tx" what
it sent. :class:`ReplaySerial` stands where pyserial's port would be: every byte a driver
writes must be the next recorded "rx" byte, and the recorded replies are released only
once their command has been written, so a driver that sends one wrong byte fails at once.
"""

from __future__ import annotations

import json
import time
from collections import deque
from pathlib import Path


class ReplayMismatch(AssertionError):
    """The driver wrote something other than the recording."""


def load_recording(path: str | Path) -> list[tuple[str, bytes]]:
    """(direction, bytes) pairs from a JSON-lines recording; lines without "dir" are headers."""
    events = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        entry = json.loads(line)
        if "dir" in entry:
            events.append((entry["dir"], entry["data"].encode("latin-1")))
    return events


class ReplaySerial:
    """The subset of ``serial.Serial`` the chembt drivers use, answering from a recording."""

    def __init__(self, events: list[tuple[str, bytes]], port: str = "replay", timeout: float = 0.005, **_settings):
        self.port = port
        self.timeout = timeout
        self._events = deque((direction, bytearray(data)) for direction, data in events)
        self._input = bytearray()
        self.written = bytearray()

    def _release_replies(self) -> None:
        while self._events and self._events[0][0] == "tx":
            self._input += self._events.popleft()[1]

    def write(self, data: bytes) -> int:
        self.written += data
        view = bytes(data)
        while view:
            if not self._events or self._events[0][0] != "rx":
                raise ReplayMismatch(f"wrote {view!r} where the recording has no more commands")
            expected = self._events[0][1]
            n = min(len(view), len(expected))
            if view[:n] != bytes(expected[:n]):
                raise ReplayMismatch(f"wrote {view[:n]!r}, the recording has {bytes(expected[:n])!r}")
            del expected[:n]
            view = view[n:]
            if not expected:
                self._events.popleft()
        self._release_replies()
        return len(data)

    @property
    def in_waiting(self) -> int:
        return len(self._input)

    def read(self, size: int = 1) -> bytes:
        if not self._input:
            time.sleep(self.timeout)  # what a port with nothing to read does
            return b""
        chunk = bytes(self._input[:size])
        del self._input[:size]
        return chunk

    def reset_input_buffer(self) -> None:
        self._input.clear()

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass

    def finished(self) -> bool:
        """Every recorded byte was exchanged."""
        return not self._events and not self._input


class ReplayFactory:
    """A ``serial_factory`` answering from one recording; ``.port`` holds the last port it opened."""

    def __init__(self, events: list[tuple[str, bytes]]):
        self.events = events
        self.port: ReplaySerial | None = None

    def __call__(self, port: str, **settings) -> ReplaySerial:
        self.port = ReplaySerial(self.events, port, **{k: v for k, v in settings.items() if k == "timeout"})
        return self.port


def replay_factory(path: str | Path) -> ReplayFactory:
    """A ``serial_factory`` for the drivers that opens the recording at ``path``; ``.port`` holds the last one."""
    return ReplayFactory(load_recording(path))
