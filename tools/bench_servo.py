#!/usr/bin/env python3
"""Benchmark panda8's wrist servo link against the XM540-W150 emulator on a pseudo-terminal.

What it measures: the round trip of a PING and of one state read (present velocity and
position, one READ), and how closely a streamed trajectory is followed (goal positions at
50 Hz, the servo's profile limits, the emulator's physics): the error between the present
position, stamped when read, and the trajectory at that time. On a pty the link has no
bit time, so the round trips are the software's (driver + emulator thread); a real bus adds
the bytes' transfer time (33 bytes for a state read: 5.7 ms at 57600 baud, 0.33 ms at 1 Mbps).

    python3 tools/bench_servo.py [--repeats N] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from chembt.devices.dynamixel import WristServo  # noqa: E402
from chembt.devices.emulators import start_emulator  # noqa: E402


def round_trips(call, repeats: int) -> float:
    """Median milliseconds of ``call``."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        call()
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000)


def tracking(servo: WristServo, duration_s: float, amplitude: float) -> dict:
    """Follow a cosine move of ``amplitude`` rad in ``duration_s``; errors against the plan."""
    times = np.arange(0.0, duration_s + 1e-9, 0.01)
    positions = amplitude * (1 - np.cos(np.pi * times / duration_s)) / 2
    servo.move_to(0.0)
    while abs(servo.joint_state()[0]) > 0.003:
        time.sleep(0.01)
    sent = servo.goals_sent
    start = servo._now()
    servo.follow(times, positions, start=start)
    errors = []
    while servo.is_following():
        q, _, stamp = servo.joint_state()
        errors.append(q - np.interp(stamp - start, times, positions))
        time.sleep(0.005)
    settled_s = servo._now() - start - duration_s
    errors = np.abs(errors)
    return {
        "peak_velocity_rad_s": amplitude * np.pi / (2 * duration_s),
        "max_error_rad": float(errors.max()),
        "rms_error_rad": float(np.sqrt(np.mean(errors**2))),
        "settled_after_end_s": settled_s,
        "end_error_rad": abs(servo.joint_state()[0] - amplitude),
        "goals_per_s": (servo.goals_sent - sent) / (duration_s + settled_s),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200, help="round trips per figure (default 200)")
    parser.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    args = parser.parse_args(argv)
    server = start_emulator("dynamixel")
    servo = WristServo(server.path)
    try:
        figures = {
            "ping_ms": round_trips(servo.servo.ping, args.repeats),
            "state_read_ms": round_trips(servo.joint_state, args.repeats),
            "follow_slow": tracking(servo, 2.0, 1.0),
            "follow_fast": tracking(servo, 1.0, 1.2),
        }
    finally:
        servo.close()
        server.stop()
    figures["machine"] = f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}"
    print(f"{'figure':<28}{'value':>12}")
    print(f"{'PING round trip (ms)':<28}{figures['ping_ms']:>12.3f}")
    print(f"{'state read (ms)':<28}{figures['state_read_ms']:>12.3f}")
    for name in ("follow_slow", "follow_fast"):
        f = figures[name]
        print(f"{name} (peak {f['peak_velocity_rad_s']:.2f} rad/s)")
        for key in ("max_error_rad", "rms_error_rad", "end_error_rad", "settled_after_end_s", "goals_per_s"):
            print(f"  {key:<26}{f[key]:>12.4f}")
    print(figures["machine"])
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
