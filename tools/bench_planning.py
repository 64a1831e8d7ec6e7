#!/usr/bin/env python3
"""Planning time of each example experiment, on paper_lab and on the cluttered bench.

Every experiment in trees/*.xdl is planned on each lab with all of the planner's
optimisations on, and then with each one switched off in turn:

* ``all``: focused (optimistic) stream planning, stream results reused across goals,
  cheap streams evaluated first, no Fast Downward call for goals that already hold;
* ``no-reuse``: grasps, IK, motions and collision tests forgotten after every goal;
* ``no-cheap-first``: the stream plan evaluated in plan order (motions may be planned
  before the IK that would have failed);
* ``no-one-step``: Fast Downward is called even for goals that hold already or need
  one action (stir, heat, observe from where the arm is);
* ``no-prune``: configurations and motions of vessels a goal does not touch are kept
  in its problem (every sampled configuration joined to every other by a motion);
* ``incremental``: PDDLStream's incremental baseline (every stream instance evaluated up
  to the complexity limit before planning on real facts only).

``--whole-command`` also times ``chembt plan`` as a user runs it (a fresh process:
imports, loading, planning, printing), which is the headline figure.

Each run's CPU time is reported beside its wall time (``cpu s``: this process's and its children's,
Fast Downward included; for ``--whole-command``, the command's): on a shared machine the wall time
measures the load as much as the planner, the CPU time much less so.

    python3 tools/bench_planning.py --repeats 3 --json bench.json
    python3 tools/bench_planning.py --experiments solubility_nacl --labs paper_lab --configs all --whole-command
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from chembt.errors import ChembtError  # noqa: E402
from chembt.resources import tree_file  # noqa: E402
from chembt.tamp import PlannerOptions, plan_experiment  # noqa: E402
from chembt.world.layout import load_lab  # noqa: E402
from chembt.xdl import parse_file  # noqa: E402

CONFIGS = {
    "all": {},
    "no-reuse": {"reuse_streams": False},
    "no-cheap-first": {"cheap_streams_first": False},
    "no-one-step": {"one_step": False},
    "no-prune": {"prune_confs": False},
    "incremental": {"algorithm": "incremental"},
}
LABS = ("paper_lab", "paper_lab_clutter")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--experiments", nargs="*", help="experiment names (default: every trees/*.xdl)")
    parser.add_argument("--labs", nargs="*", default=list(LABS), help="lab layouts under trees/labs (default: both)")
    parser.add_argument(
        "--configs", nargs="*", default=list(CONFIGS), choices=list(CONFIGS), help="planner configurations"
    )
    parser.add_argument("--robot", default="panda8", choices=("panda7", "panda8"))
    parser.add_argument("--seed", type=int, default=0, help="first seed; repeat k uses seed + k")
    parser.add_argument("--repeats", type=int, default=1, help="runs per cell (the median is reported)")
    parser.add_argument("--time-budget", type=float, default=120.0, help="planning time limit per run (s)")
    parser.add_argument(
        "--whole-command", action="store_true", help="also time `chembt plan` in a fresh process ('all' only)"
    )
    parser.add_argument("--json", metavar="OUT", help="write the results as JSON")
    args = parser.parse_args(argv)

    names = args.experiments or sorted(p.stem for p in tree_file("").glob("*.xdl"))
    results = []
    for name in names:
        experiment = parse_file(tree_file(f"{name}.xdl"))
        for lab_name in args.labs:
            lab = load_lab(tree_file(f"labs/{lab_name}.yaml"))
            for config in args.configs:
                runs = []
                for k in range(args.repeats):
                    t0, c0 = time.perf_counter(), _cpu_s()
                    try:
                        plan = plan_experiment(
                            experiment,
                            lab,
                            args.robot,
                            seed=args.seed + k,
                            time_budget=args.time_budget,
                            options=PlannerOptions(**CONFIGS[config]),
                        )
                        runs.append(
                            {
                                "ok": True,
                                "time_s": time.perf_counter() - t0,
                                "cpu_s": _cpu_s() - c0,
                                "stats": plan.stats,
                                "actions": len(plan.actions()),
                            }
                        )
                    except ChembtError as exc:
                        runs.append(
                            {
                                "ok": False,
                                "time_s": time.perf_counter() - t0,
                                "cpu_s": _cpu_s() - c0,
                                "reason": str(exc).splitlines()[0],
                            }
                        )
                row = _summarise(name, lab_name, config, runs)
                results.append(row)
                _print_row(row)
            if args.whole_command:
                row = _whole_command(name, lab_name, args)
                results.append(row)
                _print_row(row)
    print()
    _print_table(results)
    if args.json:
        out = {
            "machine": f"{platform.machine()}, {_cores()} cores, {platform.python_implementation()} {platform.python_version()}",
            "robot": args.robot,
            "seed": args.seed,
            "repeats": args.repeats,
            "results": results,
        }
        Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"wrote {args.json}")
    return 0


def _summarise(name, lab, config, runs) -> dict:
    times = [r["time_s"] for r in runs]
    ok = [r for r in runs if r["ok"]]
    row = {
        "experiment": name,
        "lab": lab,
        "config": config,
        "runs": len(runs),
        "solved": len(ok),
        "median_s": round(statistics.median(times), 3),
        "min_s": round(min(times), 3),
        "max_s": round(max(times), 3),
        "times_s": [round(t, 3) for t in times],
        "cpu_median_s": round(statistics.median(r["cpu_s"] for r in runs), 3),
        "cpu_s": [round(r["cpu_s"], 3) for r in runs],
    }
    if ok:
        stats = ok[0]["stats"]
        row.update(
            {
                "fd_calls": stats.get("fd_calls", 0),
                "stream_calls": stats.get("stream_calls", 0),
                "motion_plans": stats.get("motion_plans", 0),
                "actions": ok[0]["actions"],
                "blockers_moved": stats.get("blockers_moved", []),
            }
        )
    failed = [r for r in runs if not r["ok"]]
    if failed:
        row["reason"] = failed[0]["reason"]
    return row


def _whole_command(name, lab, args) -> dict:
    """`chembt plan` in a fresh interpreter, as a user types it."""
    times, cpus, solved = [], [], 0
    for k in range(args.repeats):
        cmd = [
            sys.executable,
            "-m",
            "chembt",
            "plan",
            str(tree_file(f"{name}.xdl")),
            "--lab",
            str(tree_file(f"labs/{lab}.yaml")),
            "--robot",
            args.robot,
            "--seed",
            str(args.seed + k),
            "--quiet",
        ]
        t0, c0 = time.perf_counter(), _children_cpu_s()
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        times.append(time.perf_counter() - t0)
        cpus.append(_children_cpu_s() - c0)
        solved += proc.returncode == 0
    return {
        "experiment": name,
        "lab": lab,
        "config": "whole-command",
        "runs": len(times),
        "solved": solved,
        "median_s": round(statistics.median(times), 3),
        "min_s": round(min(times), 3),
        "max_s": round(max(times), 3),
        "times_s": [round(t, 3) for t in times],
        "cpu_median_s": round(statistics.median(cpus), 3),
        "cpu_s": [round(c, 3) for c in cpus],
    }


def _children_cpu_s() -> float:
    """User + system CPU seconds of the finished children (a waited-for command and what it started)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _cpu_s() -> float:
    """This process's CPU seconds (all threads) plus its finished children's (Fast Downward)."""
    return time.process_time() + _children_cpu_s()


def _print_row(row) -> None:
    print(
        f"{row['experiment']:<24} {row['lab']:<18} {row['config']:<15} {row['solved']}/{row['runs']} "
        f"median {row['median_s']:.2f} s (cpu {row['cpu_median_s']:.2f} s)"
        + (f"  ({row['reason']})" if row.get("reason") else ""),
        flush=True,
    )


def _print_table(results) -> None:
    head = f"{'experiment':<24} {'lab':<18} {'config':<15} {'solved':>6} {'median s':>9} {'min s':>7} {'max s':>7} {'cpu s':>7} {'FD':>4} {'streams':>7} {'motions':>7}"
    print(head)
    print("-" * len(head))
    for r in results:
        print(
            f"{r['experiment']:<24} {r['lab']:<18} {r['config']:<15} {r['solved']:>3}/{r['runs']:<2} {r['median_s']:>9.2f} "
            f"{r['min_s']:>7.2f} {r['max_s']:>7.2f} {r['cpu_median_s']:>7.2f} {r.get('fd_calls', ''):>4} {r.get('stream_calls', ''):>7} {r.get('motion_plans', ''):>7}"
        )


def _cores() -> int:
    return os.cpu_count() or 1


if __name__ == "__main__":
    sys.exit(main())
