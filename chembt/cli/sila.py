"""``chembt sila serve LAB.yaml``: each instrument of the bench as a SiLA 2 server.

One server per device, on consecutive ports from ``--port``, each around chembt's own driver:
over the layout's serial ports, or with ``--emulate`` over the byte-exact emulators on
pseudo-terminals inside this process (``--fault DEVICE=SPEC`` injects an emulator fault, as
``chembt emulate --fault`` does). TLS with a self-signed certificate generated at start; each
server's certificate is written to ``--cert-dir`` as ``<device id>.pem`` for clients to trust.
``--insecure`` is accepted only on localhost. One line per server is printed; it serves until
Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from dataclasses import replace
from pathlib import Path

from chembt.backends.real import open_devices
from chembt.capabilities import WallClock
from chembt.devices.emulators import FaultInjector, parse_fault_spec, start_emulator
from chembt.errors import DeviceError, InputError
from chembt.sila.server import is_local, serve_drivers
from chembt.world.layout import load_lab

EMULATORS = {"ika_ret_control_visc": "ika", "sartorius_entris": "sartorius"}


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "sila",
        help="SiLA 2: serve the bench's instruments as SiLA 2 servers",
        description="SiLA 2 (the lab-automation standard) for chembt's instruments.",
    )
    sub = parser.add_subparsers(dest="sila_command", metavar="COMMAND", required=True)
    serve = sub.add_parser(
        "serve", help="each instrument of LAB.yaml as a SiLA 2 server", description=__doc__.split("\n\n", 1)[1]
    )
    serve.add_argument("lab", metavar="LAB.yaml", help="the lab layout whose devices are served")
    serve.add_argument(
        "--emulate",
        action="store_true",
        help="serve the byte-exact emulators (on pseudo-terminals in this process), not the serial ports",
    )
    serve.add_argument(
        "--host", default="127.0.0.1", help="the address the servers listen on and clients dial (default 127.0.0.1)"
    )
    serve.add_argument(
        "--port",
        type=int,
        default=50052,
        metavar="N",
        help="the first server's port; the next device gets N+1, and so on (default 50052)",
    )
    serve.add_argument("--insecure", action="store_true", help="no TLS (localhost only)")
    serve.add_argument(
        "--cert-dir",
        default="sila-certs",
        metavar="DIR",
        help="where each server's certificate goes as <device id>.pem (default ./sila-certs)",
    )
    serve.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="DEVICE=SPEC",
        help="with --emulate: an emulator fault for DEVICE, SPEC as in 'chembt emulate --fault' "
        "(e.g. hotplate=disconnect:IN_PV_90:after=2); repeatable",
    )
    serve.add_argument("--discovery", action="store_true", help="announce the servers by SiLA Server Discovery (mDNS)")
    serve.add_argument("--verbose", action="store_true", help="log every SiLA 2 call and error (sila2's log)")
    serve.set_defaults(func=run_serve)


def _faults(specs: list[str], lab) -> dict[str, FaultInjector]:
    rules: dict[str, list] = {}
    for text in specs:
        device, sep, spec = text.partition("=")
        if not sep or device not in lab.devices:
            raise InputError(f"--fault {text!r}: expected DEVICE=SPEC with DEVICE one of {', '.join(lab.devices)}")
        try:
            rules.setdefault(device, []).append(parse_fault_spec(spec))
        except ValueError as exc:
            raise InputError(f"--fault {text!r}: {exc}") from None
    return {device: FaultInjector(found) for device, found in rules.items()}


def _checked(args) -> None:
    if not 0 < args.port < 65536:
        raise InputError(f"--port {args.port}: expected a TCP port (1 to 65535)")
    if args.insecure and not is_local(args.host):
        raise InputError(
            f"--insecure is allowed only on localhost, not on --host {args.host}: SiLA 2 servers on a network use TLS"
        )
    if args.host in ("0.0.0.0", "::", "") and not args.insecure:
        raise InputError(
            f"--host {args.host!r}: give the address clients dial (the generated certificate names it), not a wildcard"
        )
    if args.fault and not args.emulate:
        raise InputError("--fault needs --emulate (faults are injected into the emulators)")


def run_serve(args: argparse.Namespace) -> int:
    _checked(args)
    lab = load_lab(Path(args.lab))
    serial = {did: device for did, device in lab.devices.items() if device.sila is None}
    if not serial:
        raise InputError(f"{args.lab}: no device to serve (every device is already reached through SiLA 2)")
    if args.port + len(serial) - 1 > 65535:
        raise InputError(f"--port {args.port}: {len(serial)} servers would run past port 65535")
    faults = _faults(args.fault, lab)
    emulators = []
    drivers: dict = {}
    served = []
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        if args.emulate:
            ports = {}
            for did, device in serial.items():
                emulator = start_emulator(EMULATORS[device.model], faults=faults.get(did), settings=device.serial)
                emulators.append(emulator)
                ports[did] = replace(device, port=emulator.path)
            lab = replace(lab, devices=ports)
        else:
            lab = replace(lab, devices=serial)
        drivers = open_devices(lab, WallClock(), polled=False)
        served = serve_drivers(
            drivers,
            {did: d.model for did, d in serial.items()},
            args.host,
            args.port,
            insecure=args.insecure,
            cert_dir=Path(args.cert_dir),
            discovery=args.discovery,
            verbose=args.verbose,
        )
        for server in served:
            print(server.describe(), flush=True)
        print(
            f"serving {len(served)} SiLA 2 server(s){' over the emulators' if args.emulate else ''}; Ctrl-C to stop",
            file=sys.stderr,
            flush=True,
        )
        while not stop.wait(0.2):
            broken = next((e for e in emulators if e.error is not None), None)
            if broken is not None:
                raise DeviceError(f"an emulator failed: {broken.error}")
    finally:
        for server in served:
            server.stop()
        for driver in drivers.values():
            driver.close()
        for emulator in emulators:
            emulator.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print("stopped", file=sys.stderr, flush=True)
    return 0
