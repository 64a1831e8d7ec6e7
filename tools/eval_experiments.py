#!/usr/bin/env python3
"""The paper's experiments end to end in simulation: success, solubility error, speed and memory.

Each run is ``chembt run EXP --seed S --robot R --record DIR`` in its own process (the
simulator randomises physics and vessel poses by seed; the run perceives, plans and
executes with refinement), read back from its summary.json and events.jsonl. The runs go
through the campaign engine (chembt.campaign.engine: Ray, ``--jobs`` workers, or the
cluster at ``--address``; a run that crashes is retried once). Peak resident memory is the
child's own (``os.wait4``), so parallel runs do not blur it.

    python3 tools/eval_experiments.py --runs 20 --jobs 2 --json experiments.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from chembt.campaign.engine import Engine, Job  # noqa: E402
from chembt.campaign.runs import supervise  # noqa: E402

EXPERIMENTS = ("solubility_nacl", "solubility_sucrose", "solubility_alum", "recrystallization_alum")
SOLUTES = {"solubility_nacl": "nacl", "solubility_sucrose": "sucrose", "solubility_alum": "alum"}


def _planning_time(events_path: Path) -> float | None:
    if not events_path.is_file():
        return None
    with events_path.open() as fh:
        for line in fh:
            if '"kind": "plan"' in line:
                stats = json.loads(line).get("stats") or {}
                return stats.get("planning_time_s")
    return None


def one_run(experiment: str, robot: str, seed: int, timeout_s: float) -> dict:
    """Run one seeded experiment in a child process and judge it."""
    from chembt.chemistry import solubility_g_per_100g

    xdl = REPO / "trees" / f"{experiment}.xdl"
    with tempfile.TemporaryDirectory(prefix="chembt-eval-") as tmp:
        record = Path(tmp) / "record"
        cmd = [
            sys.executable,
            "-m",
            "chembt",
            "run",
            str(xdl),
            "--seed",
            str(seed),
            "--robot",
            robot,
            "--record",
            str(record),
        ]
        t0 = time.perf_counter()
        exit_code, peak_rss_mib, _, stderr = supervise(cmd, Path(tmp), timeout_s)  # the child's own peak memory
        wall = time.perf_counter() - t0
        summary_path = record / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
        planning = _planning_time(record / "events.jsonl")
    results = summary.get("results") or {}
    row = {
        "experiment": experiment,
        "robot": robot,
        "seed": seed,
        "exit_code": exit_code,
        "success": exit_code == 0 and summary.get("outcome") == "done",
        "reason": summary.get("reason") or ((stderr or "").strip().splitlines() or ["no summary"])[-1][:300],
        "error_pct": None,
        "planning_time_s": planning,
        "wall_time_s": round(summary.get("wall_time_s") or wall, 2),
        "sim_time_s": summary.get("sim_time_s"),
        "peak_rss_mib": peak_rss_mib,
    }
    if experiment in SOLUTES and results.get("solubility_g_per_100g") is not None:
        measured = float(results["solubility_g_per_100g"])
        temperature = float(results.get("temperature_c") or 20.0)
        literature = solubility_g_per_100g(SOLUTES[experiment], temperature)
        row.update(
            solubility_g_per_100g=measured,
            literature_g_per_100g=round(literature, 3),
            temperature_c=temperature,
            error_pct=round(100.0 * abs(measured - literature) / literature, 3),
        )
        detail = results.get("solubility") or {}  # how it was measured: where an error comes from
        row.update(
            {key: detail[key] for key in ("solute_g", "water_g", "water_interval_g", "increments") if key in detail}
        )
    elif experiment in SOLUTES and row["success"]:
        row.update(success=False, reason="done but no solubility in the results")
    if experiment == "recrystallization_alum" and row["success"]:
        crystals = (results.get("recrystallisation") or {}).get("crystals_observed")
        if crystals is False:
            row.update(success=False, reason="no crystals observed")
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=20, help="seeded runs of each experiment and robot (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel: local Ray workers (default 2)")
    parser.add_argument("--address", help="run on the Ray cluster at this address instead (ray start --head)")
    parser.add_argument("--robot", action="append", choices=("panda7", "panda8"), help="robots (default: both)")
    parser.add_argument("--experiment", action="append", choices=EXPERIMENTS, help="experiments (default: all four)")
    parser.add_argument("--timeout", type=float, default=1800.0, help="wall-clock limit of one run in s (default 1800)")
    parser.add_argument("--json", metavar="OUT", help="write the results as JSON")
    args = parser.parse_args(argv)

    robots = args.robot or ["panda8", "panda7"]
    experiments = args.experiment or list(EXPERIMENTS)
    # seed by seed: a batch stopped early has every experiment and robot for the seeds it ran
    jobs = [(e, r, s) for s in range(args.seed, args.seed + args.runs) for e in experiments for r in robots]
    rows = []
    engine_jobs = [
        Job(f"{e} {r} {s}", one_run, (e, r, s, args.timeout), timeout_s=args.timeout + 120.0, fresh_process=False)
        for e, r, s in jobs
    ]
    with Engine(workers=None if args.address else max(1, args.jobs), address=args.address) as engine:
        # each run is printed and saved as it finishes: a batch stopped early still reports what it ran
        for result in engine.run(engine_jobs):
            experiment, robot, seed = result.key.split()
            row = (
                result.value
                if result.ok
                else {
                    "experiment": experiment,
                    "robot": robot,
                    "seed": int(seed),
                    "exit_code": None,
                    "success": False,
                    "reason": result.error,
                    "error_pct": None,
                    "planning_time_s": None,
                    "wall_time_s": round(result.wall_s, 2),
                    "sim_time_s": None,
                    "peak_rss_mib": None,
                }
            )
            row["attempts"] = result.attempts
            rows.append(row)
            err = "" if row["error_pct"] is None else f", error {row['error_pct']:.2f} %"
            print(
                f"{row['experiment']} {row['robot']} seed {row['seed']}: "
                f"{'ok' if row['success'] else 'FAILED ' + row['reason'][:100]}{err} ({row['wall_time_s']:.0f} s wall)",
                file=sys.stderr,
                flush=True,
            )
            if args.json:
                Path(args.json).write_text(json.dumps({"results": rows}, indent=1))
    rows.sort(key=lambda row: (experiments.index(row["experiment"]), robots.index(row["robot"]), row["seed"]))

    print(
        f"{'experiment':<24} {'robot':<7} {'runs':>4} {'success':>8} {'mean err %':>10} {'max err %':>9} "
        f"{'plan s':>7} {'wall s':>7} {'x real':>7} {'peak MiB':>9}"
    )
    for e in experiments:
        for r in robots:
            sel = [row for row in rows if row["experiment"] == e and row["robot"] == r]
            errs = [row["error_pct"] for row in sel if row["error_pct"] is not None]
            plans = [row["planning_time_s"] for row in sel if row["planning_time_s"] is not None]
            walls = [row["wall_time_s"] for row in sel if row["wall_time_s"]]
            speed = [row["sim_time_s"] / row["wall_time_s"] for row in sel if row["sim_time_s"] and row["wall_time_s"]]
            rss = [row["peak_rss_mib"] for row in sel if row["peak_rss_mib"]]
            med = lambda xs: sorted(xs)[len(xs) // 2] if xs else None  # noqa: E731
            fmt = lambda v, f="{:.2f}": "-" if v is None else f.format(v)  # noqa: E731
            print(
                f"{e:<24} {r:<7} {len(sel):>4} {sum(x['success'] for x in sel) / max(len(sel), 1):>8.0%} "
                f"{fmt(sum(errs) / len(errs) if errs else None):>10} {fmt(max(errs) if errs else None):>9} "
                f"{fmt(med(plans)):>7} {fmt(med(walls), '{:.0f}'):>7} {fmt(med(speed), '{:.1f}'):>7} "
                f"{fmt(max(rss) if rss else None, '{:.0f}'):>9}"
            )
    failures = [row for row in rows if not row["success"]]
    for row in failures:
        print(f"  failed: {row['experiment']} {row['robot']} seed {row['seed']}: {row['reason'][:160]}")
    if args.json:
        Path(args.json).write_text(json.dumps({"results": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
