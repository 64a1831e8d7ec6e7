#!/usr/bin/env python3
"""The campaign engine's figures: Ray's start-up, its per-task overhead, the memory with N workers, and the
throughput of a campaign with 1 worker against N (issue 22: 2 workers on this 2-core machine >= 1.8x of 1).

* start-up: ``ray.init(num_cpus=N)`` until the cluster answers, and ``ray.shutdown``;
* per-task overhead: empty tasks one after another on 1 worker, in a reused worker and in a fresh worker
  process per task (``max_calls=1``, what an evaluation's in-process job gets);
* memory: the resident memory of this process and every process it started (Ray's GCS, raylet, workers)
  with N workers warm, and its peak during each throughput campaign (the runs' processes too), from /proc;
* throughput: the same campaign (default trees/campaigns/bench.yaml: short stir-and-heat runs) with 1 worker
  and with N, each into a fresh folder (each campaign starts its own Ray); runs per hour and the ratio, with
  and without Ray's start-up in the campaign's wall time.

    python3 tools/bench_campaign.py [--workers 2] [--tasks 50] [--campaign trees/campaigns/bench.yaml] [--json OUT]
        [--skip-throughput]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import ray  # noqa: E402
from rich.console import Console  # noqa: E402

from chembt.campaign.driver import run_campaign  # noqa: E402
from chembt.campaign.engine import Engine, Job  # noqa: E402
from chembt.campaign.spec import load_campaign  # noqa: E402

PAGE_KIB = os.sysconf("SC_PAGE_SIZE") / 1024.0


def nothing(i: int) -> int:
    return i


def rss_mib(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/statm") as fh:
            return int(fh.read().split()[1]) * PAGE_KIB / 1024.0
    except (OSError, IndexError, ValueError):
        return 0.0


def descendants(root: int) -> list[int]:
    """``root`` and every process below it (Ray's daemons and workers are children of the driver)."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    parents[int(entry)] = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    out, frontier = [root], [root]
    while frontier:
        frontier = [pid for pid, ppid in parents.items() if ppid in frontier]
        out += frontier
    return out


class MemorySampler(threading.Thread):
    """The resident memory of this process and all below it (Ray, its workers, their chembt runs), each second."""

    def __init__(self):
        super().__init__(daemon=True)
        self.stop = threading.Event()
        self.peak_mib = 0.0

    def run(self) -> None:
        while not self.stop.wait(1.0):
            self.peak_mib = max(self.peak_mib, sum(rss_mib(p) for p in descendants(os.getpid())))


def startup(workers: int) -> dict:
    t0 = time.perf_counter()
    engine = Engine(workers=workers)
    engine.start()
    ray.get(ray.remote(nothing).remote(0))  # the first task: a worker is up
    up = time.perf_counter() - t0
    t1 = time.perf_counter()
    engine.close()
    return {"init_s": engine.stats.startup_s, "first_task_s": up, "shutdown_s": time.perf_counter() - t1}


def overhead(tasks: int, workers: int) -> dict:
    """Per-task wall time of empty tasks, sequential on one worker (reused, fresh process); memory with N warm."""
    out = {}
    with Engine(workers=workers) as engine:
        for fresh in (False, True):
            list(engine.run([Job("warm", nothing, (0,), fresh_process=fresh)]))
            times = []
            for i in range(tasks):
                t0 = time.perf_counter()
                list(engine.run([Job(str(i), nothing, (i,), fresh_process=fresh)]))
                times.append(time.perf_counter() - t0)
            out["fresh_process" if fresh else "reused_worker"] = {
                "median_ms": 1000 * statistics.median(times),
                "mean_ms": 1000 * statistics.fmean(times),
            }
        # N workers warm: N tasks at once that hold their worker a moment
        list(engine.run([Job(f"m{i}", time.sleep, (2.0,), fresh_process=False) for i in range(workers)]))
        pids = descendants(os.getpid())
        out["memory_mib"] = {
            "total": round(sum(rss_mib(p) for p in pids), 1),
            "driver": round(rss_mib(os.getpid()), 1),
            "processes": len(pids),
        }
    return out


def throughput(campaign: Path, workers: int, console: Console) -> dict:
    spec = load_campaign(campaign)
    out = {"campaign": str(campaign), "runs": len(spec.runs)}
    with tempfile.TemporaryDirectory(prefix="chembt-bench-") as tmp:
        for n in (1, workers):
            sampler = MemorySampler()
            sampler.start()
            t0 = time.perf_counter()
            outcome = run_campaign(spec, out=Path(tmp) / f"w{n}", workers=n, report=False, console=console)
            wall = time.perf_counter() - t0
            sampler.stop.set()
            sampler.join()
            out[f"workers_{n}"] = {
                "wall_s": round(wall, 1),
                "ok": len(outcome.status.done),
                "peak_memory_mib": round(sampler.peak_mib, 1),
                "ray_startup_s": round(outcome.startup_s or 0.0, 1),
                "runs_per_hour_after_startup": round(3600 * len(spec.runs) / (wall - (outcome.startup_s or 0.0)), 1),
                "failed": len(outcome.status.failed),
                "runs_per_hour": round(3600 * len(spec.runs) / wall, 1),
                "run_wall_s_median": statistics.median(
                    [float(r["wall_time_s"]) for r in outcome.rows if r.get("wall_time_s")] or [0.0]
                ),
            }
    out["ratio"] = round(out[f"workers_{workers}"]["runs_per_hour"] / out["workers_1"]["runs_per_hour"], 3)
    out["ratio_after_startup"] = round(
        out[f"workers_{workers}"]["runs_per_hour_after_startup"] / out["workers_1"]["runs_per_hour_after_startup"], 3
    )
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2, help="workers to compare with 1 (default 2)")
    parser.add_argument("--tasks", type=int, default=50, help="empty tasks for the per-task overhead (default 50)")
    parser.add_argument("--campaign", type=Path, default=REPO / "trees/campaigns/bench.yaml")
    parser.add_argument("--skip-throughput", action="store_true", help="only start-up, overhead and memory")
    parser.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    args = parser.parse_args(argv)
    console = Console(stderr=True)
    figures = {"cpus": os.cpu_count(), "ray": ray.__version__, "workers": args.workers}
    figures["startup"] = startup(args.workers)
    figures["overhead"] = overhead(args.tasks, args.workers)
    if not args.skip_throughput:
        figures["throughput"] = throughput(args.campaign, args.workers, console)
    s, o = figures["startup"], figures["overhead"]
    print(f"{'figure':<44} {'value':>12}")
    label = f"ray.init, {args.workers} workers (s)"
    print(f"{label:<44} {s['init_s']:>12.2f}")
    print(f"{'ray.init to the first task done (s)':<44} {s['first_task_s']:>12.2f}")
    print(f"{'ray.shutdown (s)':<44} {s['shutdown_s']:>12.2f}")
    print(f"{'per task, reused worker, median (ms)':<44} {o['reused_worker']['median_ms']:>12.1f}")
    print(f"{'per task, fresh worker process, median (ms)':<44} {o['fresh_process']['median_ms']:>12.1f}")
    label = f"memory with {args.workers} workers warm (MiB, {o['memory_mib']['processes']} processes)"
    print(f"{label:<44} {o['memory_mib']['total']:>12.0f}")
    if "throughput" in figures:
        t = figures["throughput"]
        for n in (1, args.workers):
            w = t[f"workers_{n}"]
            label = f"{n} worker(s): {t['runs']} runs, wall (s)"
            print(f"{label:<44} {w['wall_s']:>12.1f}")
            label = f"{n} worker(s): runs per hour ({w['ok']} ok, {w['failed']} failed)"
            print(f"{label:<44} {w['runs_per_hour']:>12.1f}")
            label = f"{n} worker(s): peak memory, all processes (MiB)"
            print(f"{label:<44} {w['peak_memory_mib']:>12.0f}")
        label = f"throughput {args.workers} workers / 1 worker"
        print(f"{label:<44} {t['ratio']:>12.2f}")
        label = "  the same, Ray's start-up left out"
        print(f"{label:<44} {t['ratio_after_startup']:>12.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
