#!/usr/bin/env python3
"""Perception in simulation: pose error at working distances, and whole runs with and without refinement.

Part 1 (pose error): for each seed, the simulated lab places the vessels up to 3 cm from
their nominal poses; the camera is moved (IK + the motion planner, as in a run) to views
of each vessel's tag at each working distance, one image is taken, and what perception
makes of that one image (chembt.perception.scene) is compared with the simulator's truth:
the position of the vessel's bottom centre, the angle of the tag's full rotation as seen,
and the vessel's yaw.

Part 2 (whole experiments, ``--runs N``, 0 to skip): ``chembt run`` of the solubility
experiment with the perceived initial poses and RefineBeforeGrasp on, and again with
refinement off (``--no-refine``), each seed in its own process. Both parts run on the campaign
engine (chembt.campaign.engine: Ray with ``--jobs`` workers, or the cluster at ``--address``).

    python3 tools/eval_perception.py --seeds 5 --runs 50 [--runs-without 10] --jobs 2 --json perception.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from chembt.campaign.engine import Engine, Job  # noqa: E402

DISTANCES = (0.3, 0.4, 0.5)


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0))))


def pose_errors(seed: int, lab_path: str) -> list[dict]:
    """One image per vessel and working distance; the errors of the single-view pose."""
    from chembt.collision import CollisionWorld
    from chembt.motion.planner import MotionPlanner
    from chembt.perception.scene import SceneEstimator
    from chembt.perception.service import Perception
    from chembt.perception.views import tag_views
    from chembt.sim import SimBackend
    from chembt.world.layout import load_lab
    from chembt.world.markers import tag_pose_in_vessel

    lab = load_lab(lab_path)
    backend = SimBackend(lab, seed=seed)
    try:
        robot = backend.robot
        planner = MotionPlanner(robot, CollisionWorld.from_lab(robot, lab), rng=seed)
        perception = Perception(backend, robot, planner, lab)
        rows = []
        for vid, vessel in lab.vessels.items():
            if vessel.tag_id is None:
                continue
            for distance in DISTANCES:
                row = {"seed": seed, "vessel": vid, "distance_m": distance, "detected": False}
                for T_view in tag_views(vessel, distances=(distance,))[::2]:
                    trajectory = perception.move_camera(T_view)
                    if trajectory is None:
                        continue
                    backend.arm.follow(trajectory)
                    while backend.arm.is_following():
                        backend.step(backend.control_period)
                    backend.step(0.2)
                    image = backend.camera.capture()
                    intr = backend.camera.intrinsics()
                    single = SceneEstimator(lab)  # what perception makes of this one image
                    single.add_image(image.rgb, intr.K, intr.dist, backend.camera.pose(), image.stamp)
                    obs = single.observations.get(vid)
                    if not obs:
                        continue
                    truth = backend.truth.vessel_pose(vid)
                    truth_tag = truth @ tag_pose_in_vessel(vessel)
                    est = obs[0].T_world_vessel
                    yaw_err = math.degrees(
                        abs(
                            math.remainder(
                                math.atan2(est[1, 0], est[0, 0]) - math.atan2(truth[1, 0], truth[0, 0]), 2 * math.pi
                            )
                        )
                    )
                    row.update(
                        detected=True,
                        measured_distance_m=obs[0].distance_m,
                        position_error_mm=1000.0 * float(np.linalg.norm(est[:3, 3] - truth[:3, 3])),
                        angle_error_deg=_angle_deg(obs[0].T_world_tag[:3, :3], truth_tag[:3, :3]),
                        yaw_error_deg=yaw_err,
                        reprojection_px=obs[0].reprojection_error_px,
                    )
                    break
                rows.append(row)
        return rows
    finally:
        backend.close()


def whole_run(seed: int, experiment: str, refine: bool, robot: str | None) -> dict:
    """``chembt run`` in its own process; success and reason from its summary.json."""
    with tempfile.TemporaryDirectory() as record:
        cmd = [sys.executable, "-m", "chembt", "run", experiment, "--seed", str(seed), "--record", record]
        if not refine:
            cmd.append("--no-refine")
        if robot:
            cmd += ["--robot", robot]
        t0 = time.perf_counter()
        proc = subprocess.run(
            cmd, capture_output=True, text=True, cwd=REPO, env={**os.environ, "PYTHONWARNINGS": "ignore"}
        )
        wall = time.perf_counter() - t0
        summary_path = Path(record) / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    return {
        "seed": seed,
        "refinement": refine,
        "exit_code": proc.returncode,
        "success": proc.returncode == 0 and summary.get("outcome") == "done",
        "reason": summary.get("reason") or (proc.stderr.strip().splitlines() or [""])[-1],
        "wall_time_s": wall,
        "sim_time_s": summary.get("sim_time_s"),
        "error_pct": (summary.get("results") or {}).get("error_pct"),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeded labs for the pose-error part (default 5)")
    parser.add_argument(
        "--runs", type=int, default=50, help="seeded whole runs with and without refinement (default 50; 0 skips)"
    )
    parser.add_argument(
        "--runs-without",
        type=int,
        default=None,
        metavar="N",
        help="of those, the first N also without refinement (default: all of them)",
    )
    parser.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes: local Ray workers (default 2)")
    parser.add_argument("--address", help="run on the Ray cluster at this address instead (ray start --head)")
    parser.add_argument("--lab", default=str(REPO / "trees/labs/paper_lab.yaml"))
    parser.add_argument("--experiment", default=str(REPO / "trees/solubility_nacl.xdl"))
    parser.add_argument("--robot", choices=("panda7", "panda8"))
    parser.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    args = parser.parse_args(argv)

    seeds = list(range(args.seed, args.seed + args.seeds))
    with Engine(workers=None if args.address else max(1, args.jobs), address=args.address) as engine:
        # each seed's views in a fresh worker process (pybullet's state is per process)
        parts = {r.key: r for r in engine.run([Job(f"views {s}", pose_errors, (s, args.lab)) for s in seeds])}
        rows = []
        for seed in seeds:
            part = parts[f"views {seed}"]
            if not part.ok:
                print(f"views seed {seed}: FAILED {part.error}", file=sys.stderr, flush=True)
            rows += part.value or []
        runs = _whole_runs(engine, args, lambda done: _write(args.json, _figures(rows, done, args)))
    out = _figures(rows, runs, args)
    _print(out, rows, runs, args)
    _write(args.json, out)
    return 0


def _runs_without(args) -> int:
    """How many of the seeds also run without refinement."""
    runs = max(args.runs, 0)
    return runs if args.runs_without is None else min(max(args.runs_without, 0), runs)


def _whole_runs(engine, args, progress) -> list[dict]:
    """Each seed with and then without refinement, interleaved, so that a batch stopped early
    still compares the two on the same seeds; every finished run is printed and saved at once."""
    without = _runs_without(args)
    jobs = [
        (args.seed + k, refine) for k in range(max(args.runs, 0)) for refine in (True, False) if refine or k < without
    ]
    runs = []
    for result in engine.run(
        [
            Job(f"{seed} {refine}", whole_run, (seed, args.experiment, refine, args.robot), fresh_process=False)
            for seed, refine in jobs
        ]
    ):
        seed, refine = result.key.split()
        r = (
            result.value
            if result.ok
            else {
                "seed": int(seed),
                "refinement": refine == "True",
                "exit_code": None,
                "success": False,
                "reason": result.error,
                "wall_time_s": result.wall_s,
                "sim_time_s": None,
                "error_pct": None,
            }
        )
        runs.append(r)
        print(
            f"run seed {r['seed']} {'with' if r['refinement'] else 'without'} refinement: "
            f"{'ok' if r['success'] else 'FAILED ' + r['reason'][:100]} ({r['wall_time_s']:.0f} s wall)",
            file=sys.stderr,
            flush=True,
        )
        progress(runs)
    return runs


def _write(path, out) -> None:
    if path:
        Path(path).write_text(json.dumps(out, indent=1))


def _rate(runs, refine):
    sel = [r for r in runs if r["refinement"] == refine]
    return (sum(r["success"] for r in sel) / len(sel)) if sel else None


def _by_distance(rows) -> dict:
    by_distance = {}
    for d in DISTANCES:
        sel = [r for r in rows if r["distance_m"] == d]
        ok = [r for r in sel if r["detected"]]
        pos = [r["position_error_mm"] for r in ok]
        ang = [r["angle_error_deg"] for r in ok]
        by_distance[d] = {
            "detected": len(ok) / max(len(sel), 1),
            "median_position_error_mm": float(np.median(pos)) if pos else None,
            "p95_position_error_mm": float(np.percentile(pos, 95)) if pos else None,
            "median_angle_error_deg": float(np.median(ang)) if ang else None,
            "p95_angle_error_deg": float(np.percentile(ang, 95)) if ang else None,
        }
    return by_distance


def _figures(rows, runs, args) -> dict:
    by_distance = _by_distance(rows)
    at = by_distance[0.4]
    return {
        "median_position_error_mm": at["median_position_error_mm"],
        "median_angle_error_deg": at["median_angle_error_deg"],
        "success_with_refinement": _rate(runs, True),
        "success_without_refinement": _rate(runs, False),
        "runs_done": len(runs),
        "runs_asked": max(args.runs, 0) + _runs_without(args),
        "by_distance": {f"{d:.2f}": v for d, v in by_distance.items()},
        "views": rows,
        "runs": runs,
    }


def _print(out, rows, runs, args) -> None:
    print(f"pose error from one image (seeds {args.seed}..{args.seed + args.seeds - 1}, {len(rows)} views)")
    print(f"{'distance':>9} {'detected':>9} {'median mm':>10} {'p95 mm':>8} {'median deg':>11} {'p95 deg':>8}")
    fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
    for d in DISTANCES:
        b = out["by_distance"][f"{d:.2f}"]
        print(
            f"{d:>8.2f}m {b['detected']:>9.0%} {fmt(b['median_position_error_mm']):>10} {fmt(b['p95_position_error_mm']):>8} "
            f"{fmt(b['median_angle_error_deg']):>11} {fmt(b['p95_angle_error_deg']):>8}"
        )
    if runs:
        print(f"\nwhole runs of {Path(args.experiment).name}, poses perturbed up to 3 cm")
        for refine in (True, False):
            sel = [r for r in runs if r["refinement"] == refine]
            print(
                f"  {'with' if refine else 'without'} refinement: {sum(r['success'] for r in sel)}/{len(sel)} succeeded"
            )
            for r in sel:
                if not r["success"]:
                    print(f"    seed {r['seed']}: {r['reason'][:120]}")


if __name__ == "__main__":
    sys.exit(main())
