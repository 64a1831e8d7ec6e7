"""Byte-exact device emulators served on pseudo-terminals, with fault injection.

``serve_over_serial(twin) -> (port_path, stop)`` is what the simulator calls to run its
device twins through driver -> serial -> emulator -> twin; :func:`start_emulator` is the
same for a standalone model and returns the server (tests and ``chembt emulate`` use it).
"""

from __future__ import annotations

import time

from chembt.devices.emulators.dynamixel import DynamixelEmulator, ServoModel
from chembt.devices.emulators.faults import Fault, FaultInjector, parse_fault_spec
from chembt.devices.emulators.ika import NamurEmulator
from chembt.devices.emulators.models import StandaloneBalance, StandaloneHotplate
from chembt.devices.emulators.pty import PtyServer, serve_over_serial
from chembt.devices.emulators.sartorius import SbiEmulator

__all__ = [
    "Fault",
    "FaultInjector",
    "PtyServer",
    "parse_fault_spec",
    "serve_over_serial",
    "start_emulator",
    "make_emulator",
]


def make_emulator(kind: str, device=None, clock=None, **options):
    """The protocol emulator for ``kind`` ("ika", "sartorius" or "dynamixel") over ``device``
    (default: a standalone model)."""
    clock = clock or time.monotonic
    if kind == "ika":
        return NamurEmulator(device or StandaloneHotplate(clock=clock), clock=clock, **options)
    if kind == "sartorius":
        return SbiEmulator(device or StandaloneBalance(clock=clock), clock=clock, **options)
    if kind == "dynamixel":
        return DynamixelEmulator(device or ServoModel(clock=clock), clock=clock, **options)
    raise ValueError(f"no emulator for {kind!r}: expected ika, sartorius or dynamixel")


def start_emulator(
    kind: str, device=None, faults: FaultInjector | None = None, clock=None, on_traffic=None, **options
) -> PtyServer:
    """A started :class:`PtyServer` for ``kind``; its ``path`` is the port to open."""
    server = PtyServer(make_emulator(kind, device, clock, **options), faults, on_traffic=on_traffic)
    server.start()
    return server
