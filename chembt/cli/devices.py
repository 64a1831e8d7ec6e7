"""``chembt devices probe --driver ika|sartorius|dynamixel --port PORT``: is the device there, and what does it read?

Prints one JSON object: the driver, the port, the identity and the readings. A device that
does not answer is a DeviceError naming the port and the command, within about two
timeouts (default 1 s each): exit code 4, like every device fault.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

from chembt.devices import dynamixel, namur, sbi
from chembt.devices.probe import probe
from chembt.errors import InputError


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("devices", help="talk to lab devices over serial")
    sub = parser.add_subparsers(dest="devices_command", metavar="ACTION")
    probe = sub.add_parser(
        "probe",
        help="identify a device and print its readings as JSON",
        description="Identify a device and print its readings as JSON. Exit 4 when it does not answer.",
    )
    probe.add_argument("--driver", required=True, choices=("ika", "sartorius", "dynamixel"))
    probe.add_argument("--port", required=True, help="serial port path or pyserial URL")
    probe.add_argument("--baudrate", type=int, help="default: the device's (9600; dynamixel 57600)")
    probe.add_argument("--id", type=int, default=1, help="dynamixel: the servo's ID (default 1)")
    probe.add_argument("--bytesize", type=int, choices=(7, 8), help="default: 7")
    probe.add_argument("--parity", choices=("N", "E", "O"), help="default: E (ika), O (sartorius)")
    probe.add_argument("--stopbits", type=int, choices=(1, 2), help="default: 1")
    probe.add_argument("--timeout", type=float, help="seconds to wait for each reply (default 1; dynamixel 0.1)")
    probe.set_defaults(func=run_probe)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def _settings(args: argparse.Namespace):
    if args.timeout is not None and args.timeout <= 0:
        raise InputError(f"--timeout {args.timeout:g} must be positive")
    base = {"ika": namur.SETTINGS, "sartorius": sbi.SETTINGS, "dynamixel": dynamixel.SETTINGS}[args.driver]
    given = {
        key: getattr(args, key)
        for key in ("baudrate", "bytesize", "parity", "stopbits")
        if getattr(args, key) is not None
    }
    timeout = args.timeout if args.timeout is not None else (base.timeout_s if args.driver == "dynamixel" else 1.0)
    return replace(base, timeout_s=timeout, **given)


def run_probe(args: argparse.Namespace) -> int:
    if args.driver == "dynamixel":
        result = dynamixel.probe_servo(args.port, args.id, _settings(args))
    else:
        result = probe(args.driver, args.port, _settings(args))
    print(json.dumps(result, indent=2, ensure_ascii=False))
    return 0
