#!/usr/bin/env python3
"""What SiLA 2 costs: the latency a command gains over SiLA 2, and a whole run over SiLA 2 against serial.

Per command: the same command N times on the driver straight over serial to a byte-exact
emulator, and on a SiLA 2 client (chembt.sila.client) of a chembt server in this process
whose driver talks to another emulator of the same kind (TLS, and insecure for comparison);
median and 95th percentile in ms, and the median added by SiLA 2.

``--whole-run``: ``chembt run`` (the NaCl solubility, paper lab, seed 0) with the devices
over serial, then over SiLA 2 (SimBackend devices_over_sila), each in a fresh process (no
cache warmed by the other): the command's wall time, the run's stepping wall time and
simulated time.

    python3 tools/bench_sila.py [--n 200] [--whole-run] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from chembt.devices.emulators import start_emulator  # noqa: E402
from chembt.devices.ika import IkaRetControlVisc  # noqa: E402
from chembt.devices.sartorius import SartoriusEntris  # noqa: E402
from chembt.sila.loopback import serve_locally  # noqa: E402

MODELS = {"hotplate": "ika_ret_control_visc", "balance": "sartorius_entris"}
COMMANDS = (  # (device, what, call)
    ("hotplate", "read_probe_temperature", lambda d: d.read_probe_temperature()),
    ("hotplate", "read_weight", lambda d: d.read_weight()),
    ("hotplate", "set_temperature(50)", lambda d: d.set_temperature(50.0)),
    ("hotplate", "set_stir_speed(300)", lambda d: d.set_stir_speed(300.0)),
    ("hotplate", "stop_heater", lambda d: d.stop_heater()),
    ("balance", "read_weight", lambda d: d.read_weight()),
    ("balance", "tare", lambda d: d.tare()),
)


def _drivers():
    ika, sartorius = start_emulator("ika"), start_emulator("sartorius")
    drivers = {
        "hotplate": IkaRetControlVisc(ika.path, max_temperature_c=120.0),
        "balance": SartoriusEntris(sartorius.path),
    }
    return drivers, (ika, sartorius)


def _time(call, device, n: int) -> list[float]:
    for _ in range(5):
        call(device)  # warm-up: channels, caches
    samples = []
    for _ in range(n):
        start = time.perf_counter()
        call(device)
        samples.append((time.perf_counter() - start) * 1e3)
    return samples


def _summary(samples: list[float]) -> dict:
    ordered = sorted(samples)
    return {
        "median_ms": round(statistics.median(ordered), 3),
        "p95_ms": round(ordered[int(0.95 * (len(ordered) - 1))], 3),
    }


def command_latency(n: int) -> list[dict]:
    direct, emulators = _drivers()
    served, served_emulators = _drivers()
    insecure, insecure_emulators = _drivers()
    clients, _, stop = serve_locally(served, MODELS)
    plain, _, stop_plain = serve_locally(insecure, MODELS, insecure=True)
    rows = []
    try:
        for device, what, call in COMMANDS:
            row = {
                "device": device,
                "command": what,
                "serial": _summary(_time(call, direct[device], n)),
                "sila_tls": _summary(_time(call, clients[device], n)),
                "sila_insecure": _summary(_time(call, plain[device], n)),
            }
            row["added_ms"] = round(row["sila_tls"]["median_ms"] - row["serial"]["median_ms"], 3)
            rows.append(row)
    finally:
        for client in (*clients.values(), *plain.values()):
            client.close()
        stop()
        stop_plain()
        for driver in direct.values():
            driver.close()
        for emulator in (*emulators, *served_emulators, *insecure_emulators):
            emulator.stop()
    return rows


def whole_run(over: str) -> dict:
    """One ``chembt run`` with the devices ``over`` "serial" or "sila"."""
    from chembt.cli import main
    from chembt.cli import run as run_cli
    from chembt.sim import SimBackend

    def make_backend(args, lab, robot_name):
        return SimBackend(
            lab,
            robot=robot_name,
            seed=args.seed,
            devices_over_serial=over == "serial",
            devices_over_sila=over == "sila",
        )

    original = run_cli.make_backend
    run_cli.make_backend = make_backend
    record = Path(tempfile.mkdtemp(prefix=f"bench-sila-{over}-")) / "rec"
    try:
        start = time.perf_counter()
        code = main(["run", "--record", str(record), "--max-sim-time", "10800"])
        wall = time.perf_counter() - start
    finally:
        run_cli.make_backend = original
    summary = json.loads((record / "summary.json").read_text())
    return {
        "over": over,
        "exit": code,
        "outcome": summary["outcome"],
        "command_wall_s": round(wall, 1),
        "stepping_wall_s": round(summary.get("wall_time_s", float("nan")), 1),
        "sim_time_s": round(summary.get("sim_time_s", float("nan")), 1),
        "solubility_g_per_100g": summary.get("results", {}).get("solubility_g_per_100g"),
        "record": str(record),
    }


def whole_run_in_a_process(over: str) -> dict:
    """:func:`whole_run` in a fresh interpreter; its figures are the last line it prints."""
    done = subprocess.run([sys.executable, __file__, "--one-run", over], capture_output=True, text=True, timeout=1800)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        raise SystemExit(f"the run over {over} failed (exit {done.returncode}): {done.stderr[-2000:]}")
    return json.loads(lines[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=200, help="repetitions of each command (default 200)")
    parser.add_argument("--whole-run", action="store_true", help="also a whole chembt run over serial and over SiLA 2")
    parser.add_argument("--one-run", choices=("serial", "sila"), help=argparse.SUPPRESS)  # what --whole-run starts
    parser.add_argument("--json", metavar="OUT", help="write the figures as JSON to OUT ('-': stdout)")
    args = parser.parse_args(argv)
    if args.one_run:
        print(json.dumps(whole_run(args.one_run)), flush=True)
        return 0
    result = {"n": args.n, "commands": command_latency(args.n)}
    print(f"{'device':9} {'command':24} {'serial ms':>14} {'SiLA 2 TLS ms':>14} {'insecure ms':>14} {'added ms':>9}")
    print(f"{'':9} {'':24} {'median / p95':>14} {'median / p95':>14} {'median / p95':>14} {'(median)':>9}")
    for row in result["commands"]:
        cells = [
            f"{row[k]['median_ms']:6.2f} / {row[k]['p95_ms']:5.2f}" for k in ("serial", "sila_tls", "sila_insecure")
        ]
        print(
            f"{row['device']:9} {row['command']:24} {cells[0]:>14} {cells[1]:>14} {cells[2]:>14} {row['added_ms']:9.2f}"
        )
    if args.whole_run:
        result["runs"] = [whole_run_in_a_process("serial"), whole_run_in_a_process("sila")]
        print(f"\n{'devices over':13} {'outcome':8} {'command s':>10} {'stepping s':>11} {'sim s':>8} {'g/100 g':>8}")
        for run in result["runs"]:
            print(
                f"{run['over']:13} {run['outcome']:8} {run['command_wall_s']:10.1f} {run['stepping_wall_s']:11.1f} "
                f"{run['sim_time_s']:8.1f} {run['solubility_g_per_100g'] or float('nan'):8.2f}"
            )
        serial, sila = result["runs"]
        result["run_wall_ratio"] = round(sila["command_wall_s"] / serial["command_wall_s"], 3)
        print(f"SiLA 2 run / serial run (command wall time): {result['run_wall_ratio']:.2f}")
    if args.json:
        text = json.dumps(result, indent=2)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
