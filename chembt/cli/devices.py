"""``chembt devices probe --driver ika|sartorius --port PORT``: is the device there, and what does it read?

Prints one JSON object: the driver, the port, the identity and the readings. A device that
does not answer is a DeviceError naming the port and the command, within about two
timeouts (default 1 s each): exit code 4, like every device fault.
"""

from __future__ import annotations

import argparse


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("devices", help="talk to lab devices over serial")
    sub = parser.add_subparsers(dest="devices_command", metavar="ACTION")
    probe = sub.add_parser("probe", help="identify a device and print its readings as JSON",
                           description="Identify a device and print its readings as JSON. "
                                       "Exit 4 when it does not answer.")
    probe.add_argument("--driver", required=True, choices=("ika", "sartorius"))
    probe.add_argument("--port", required=True, help="serial port path or pyserial URL")
    probe.add_argument("--baudrate", type=int, help="default: the device's (9600)")
    probe.add_argument("--bytesize", type=int, choices=(7, 8), help="default: 7")
    probe.add_argument("--parity", choices=("N", "E", "O"), help="default: E (ika), O (sartorius)")
    probe.add_argument("--stopbits", type=int, choices=(1, 2), help="default: 1")
    probe.add_argument("--timeout", type=float, default=1.0, help="seconds to wait for each reply")
    probe.set_defaults(func=run_probe)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def _settings(args: argparse.Namespace):
    from dataclasses import replace

    from chembt.devices import namur, sbi
    from chembt.errors import InputError

    if args.timeout <= 0:
        raise InputError(f"--timeout {args.timeout:g} must be positive")
    base = namur.SETTINGS if args.driver == "ika" else sbi.SETTINGS
    given = {key: getattr(args, key) for key in ("baudrate", "bytesize", "parity", "stopbits")
             if getattr(args, key) is not None}
    return replace(base, timeout_s=args.timeout, **given)


def run_probe(args: argparse.Namespace) -> int:
    import json

    from chembt.devices.probe import probe

    print(json.dumps(probe(args.driver, args.port, _settings(args)), indent=2, ensure_ascii=False))
    return 0
