"""``chembt emulate ika|sartorius|dynamixel``: serve a device emulator on a pseudo-terminal.

The first line printed is the port's path, so a script can read it and point a driver
at it; the emulator serves until SIGINT or SIGTERM and then closes the port cleanly.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from dataclasses import replace

from chembt.devices import dynamixel, namur, sbi
from chembt.devices.emulators import FaultInjector, parse_fault_spec, start_emulator
from chembt.errors import InputError


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "emulate",
        help="serve an IKA, Sartorius or Dynamixel emulator on a pseudo-terminal",
        description="Serve a byte-exact device emulator on a pseudo-terminal. Prints the port's "
        "path on the first line and serves until stopped (Ctrl-C or SIGTERM).",
    )
    parser.add_argument(
        "device",
        choices=("ika", "sartorius", "dynamixel"),
        help="which device to emulate (dynamixel: panda8's XM540-W150 wrist servo)",
    )
    parser.add_argument(
        "--no-space", action="store_true", help="ika: end replies with CR LF only, as some firmware does"
    )
    parser.add_argument(
        "--identifier", choices=("N", "G"), help="sartorius: 22-character lines with this identifier (default 16)"
    )
    parser.add_argument(
        "--baudrate",
        type=int,
        help="the device's speed; a driver at another speed gets no answer (default 9600; dynamixel 57600)",
    )
    parser.add_argument("--id", type=int, default=1, help="dynamixel: the servo's ID (default 1)")
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="SPEC",
        help="KIND[:COMMAND][:after=N][:count=N][:delay=S]; KIND is drop, garble, late, "
        "lose or disconnect (repeatable); dynamixel commands: PING, READ_<address>, "
        "WRITE_<address>",
    )
    for kind, done in (("drop", "dropped"), ("garble", "garbled"), ("late", "delayed")):
        parser.add_argument(
            f"--{kind}-rate", type=float, default=0.0, metavar="P", help=f"probability that a reply is {done}"
        )
    parser.add_argument("--late-s", type=float, default=2.0, help="delay of a late reply (s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random faults")
    parser.add_argument("--record", metavar="FILE", help="write the traffic as JSON lines to FILE")
    parser.set_defaults(func=run)


def _faults(args: argparse.Namespace):
    rates = {kind: getattr(args, f"{kind}_rate") for kind in ("drop", "garble", "late")}
    for kind, rate in rates.items():
        if not 0.0 <= rate <= 1.0:
            raise InputError(f"--{kind}-rate {rate:g} is not a probability between 0 and 1")
    try:
        rules = [parse_fault_spec(spec) for spec in args.fault]
    except ValueError as exc:
        raise InputError(f"--fault: {exc}") from None
    return FaultInjector(rules, {k: v for k, v in rates.items() if v > 0}, seed=args.seed, late_s=args.late_s)


def run(args: argparse.Namespace) -> int:
    base = {"ika": namur.SETTINGS, "sartorius": sbi.SETTINGS, "dynamixel": dynamixel.SETTINGS}[args.device]
    options: dict[str, object] = {"settings": replace(base, baudrate=args.baudrate or base.baudrate)}
    if args.device == "dynamixel":
        if not 0 <= args.id <= dynamixel.MAX_ID:
            raise InputError(f"--id {args.id}: a Dynamixel ID is 0 to {dynamixel.MAX_ID}")
        options["servo_id"] = args.id
    elif args.device == "ika":
        options["space_before_crlf"] = not args.no_space
    elif args.identifier:
        options["identifier"] = args.identifier
    record = None
    if args.record:
        try:
            record = open(args.record, "w", encoding="utf-8")
        except OSError as exc:
            raise InputError(f"--record {args.record}: {exc.strerror}") from None
    started = time.monotonic()

    def on_traffic(direction: str, data: bytes) -> None:
        record.write(
            json.dumps({"t": round(time.monotonic() - started, 4), "dir": direction, "data": data.decode("latin-1")})
            + "\n"
        )
        record.flush()

    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    server = start_emulator(args.device, faults=_faults(args), on_traffic=on_traffic if record else None, **options)
    try:
        print(server.path, flush=True)
        print(f"emulating {args.device} on {server.path}; Ctrl-C to stop", file=sys.stderr, flush=True)
        while not stop.wait(0.2):
            if server.error is not None:
                raise server.error
    finally:
        server.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if record:
            record.close()
    print(f"stopped after {server.commands} commands", file=sys.stderr, flush=True)
    return 0
