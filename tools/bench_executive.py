"""Executive overhead: how fast the tick loop runs, with an in-memory backend and on the simulated lab.

    python3 tools/bench_executive.py [--seconds S] [--seed N] [--json OUT]

Rows: the tick loop alone (chembt.testing.fakes backend, a wait then a stir: the cost of
py_trees, the status recorder and the record), and the same plan on the simulated
paper_lab (adds pybullet and the device twins). Prints a table; ``--json`` writes it.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

from chembt.bt import Executive, RunRecord, SimClock, SkillContext, compile_plan
from chembt.plan import Action, Goal, Plan


def bench_plan(seconds: float) -> Plan:
    return Plan(
        "bench",
        "paper_lab",
        "panda8",
        0,
        [
            Goal(0, "wait", [Action("wait", {"duration_s": seconds / 2})]),
            Goal(1, "stir", [Action("stir", {"speed_rpm": 300, "duration_s": seconds / 2})]),
        ],
    )


def run_on(backend, lab, seconds: float) -> dict:
    context = SkillContext(backend=backend, lab=lab)
    root = compile_plan(bench_plan(seconds), context)
    start = time.perf_counter()
    outcome = Executive(root, context, SimClock(backend), RunRecord(None)).run()
    wall = time.perf_counter() - start
    return {
        "outcome": outcome.outcome,
        "ticks": outcome.ticks,
        "sim_time_s": round(outcome.sim_time_s, 3),
        "wall_time_s": round(wall, 3),
        "us_per_tick": round(1e6 * wall / outcome.ticks, 1),
        "real_time_factor": round(outcome.sim_time_s / wall, 1),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0, help="simulated seconds per run (default 120)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", metavar="OUT")
    args = parser.parse_args(argv)
    from chembt.resources import DEFAULT_LAB, tree_file
    from chembt.testing.fakes import FakeBackend
    from chembt.world.layout import load_lab

    lab = load_lab(tree_file(DEFAULT_LAB))
    rows = {"fake backend (tick loop alone)": run_on(FakeBackend(), lab, args.seconds)}
    try:
        from chembt.sim import SimBackend
    except ImportError:
        SimBackend = None
    if SimBackend is not None:
        backend = SimBackend(lab, seed=args.seed)
        try:
            rows[f"simulated paper_lab (seed {args.seed})"] = run_on(backend, lab, args.seconds)
        finally:
            backend.close()
    print(f"{'backend':40} {'ticks':>8} {'sim s':>8} {'wall s':>8} {'us/tick':>8} {'x real time':>12}")
    for name, r in rows.items():
        print(
            f"{name:40} {r['ticks']:>8} {r['sim_time_s']:>8.1f} {r['wall_time_s']:>8.2f} {r['us_per_tick']:>8.1f} {r['real_time_factor']:>12.1f}"
        )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(
                {
                    "machine": f"{platform.machine()}, {platform.python_version()}",
                    "seconds": args.seconds,
                    "seed": args.seed,
                    "results": rows,
                },
                fh,
                indent=2,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
