"""The paper's Table I: constrained motion planning with the 7- and the 8-DoF arm.

    python3 tools/bench_constrained.py --robot panda8 --scenario 1 --trials 50 --seed 0 \
        [--json OUT] [--dump DIR] [--planner auto|rrtconnect|prmstar] [--no-line]

The scene: paper_lab's table (top at z = 0) and the robot holding paper_lab's 250 mL
water beaker (radius 35 mm, height 95 mm) in a side grasp 45 mm above its bottom, the
beaker counted in every collision check. Positions are those of the grasped frame (the
beaker's axis at grasp height), drawn uniformly from the reachable bench volume:

    x in [0.30, 0.65] m, y in [-0.35, 0.35] m, z in [0.15, 0.40] m  (robot base at 0),

the region of the bench in front of the arm that the arm can reach holding a beaker
upright: with the beaker's bottom 45 mm below the grasp point it stays 0.1-0.35 m above
the table, within 0.3-0.75 m of the base's axis. Start and goal are at least 0.1 m apart.

Scenario 1: from the start position (its configuration from IK, maximising
manipulability) to the goal position, vessel upright within 0.1 rad the whole way.
Scenario 2: start -> a random intermediate waypoint -> goal; when a step fails the
sequence restarts from its first step, as the paper does (up to ``--restarts`` times).

A trial's "IK success": IK found a configuration for every position of the sequence.
"Plan success": a checked, timed, upright trajectory for every step. The planning time is
the wall time of one query (IK for its goal, OMPL, shortcutting, timing and the checks);
the tilt is measured on every timed trajectory (at the 1 ms control rate).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from chembt.collision import CollisionWorld  # noqa: E402
from chembt.motion.checks import max_tilt  # noqa: E402
from chembt.motion.planner import BAND_FRACTION, MotionPlanner, clear_of_limits_first  # noqa: E402
from chembt.resources import tree_file  # noqa: E402
from chembt.robots import load_robot, side_grasp  # noqa: E402
from chembt.world.layout import load_lab  # noqa: E402

VOLUME_LOW = np.array([0.30, -0.35, 0.15])
VOLUME_HIGH = np.array([0.65, 0.35, 0.40])
MIN_SEPARATION_M = 0.10
GRASP_HEIGHT_M = 0.045
TOLERANCE_RAD = 0.1


def build_scene(robot_name: str):
    """The robot, its collision world (table + held beaker) and the grasp's tool transform."""
    robot = load_robot(robot_name)
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    world = CollisionWorld(robot)
    table = lab.table
    T = np.eye(4)
    T[:3, 3] = [table.center_xy[0], table.center_xy[1], -table.thickness_m / 2]
    world.add_box("table", T, (table.size_m[0], table.size_m[1], table.thickness_m))
    beaker = lab.vessels["water_beaker"]
    grasp = side_grasp(beaker.radius_m, GRASP_HEIGHT_M)
    world.attach_vessel(beaker, grasp)
    return robot, world, grasp


def sample_positions(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    points = [rng.uniform(VOLUME_LOW, VOLUME_HIGH)]
    while len(points) < count:
        p = rng.uniform(VOLUME_LOW, VOLUME_HIGH)
        if np.linalg.norm(p - points[-1]) >= MIN_SEPARATION_M:
            points.append(p)
    return points


def pose_of(position: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = position
    return T


def run_trial(planner, robot, world, grasp, positions, rng, restarts: int, time_budget: float):
    """One trial: IK for the first position, then one constrained query per further position."""
    record = {"positions": [p.tolist() for p in positions], "queries": [], "restarts": 0}
    for attempt in range(restarts + 1):
        record["restarts"] = attempt
        starts = [
            q
            for objective in ("manipulability", "pose")
            for q in robot.ik(
                pose_of(positions[0]),
                "tcp",
                n_solutions=3,
                objective=objective,
                upright_tolerance=BAND_FRACTION * TOLERANCE_RAD,
                tool=grasp.T_tcp_grasped,
                rng=rng,
                timeout=0.5,
            )
        ]
        # the arm would stand at the start after a grasp planned the same way: the best
        # manipulability that is not pinned at a joint limit
        starts = clear_of_limits_first(robot, [q for q in starts if not world.in_collision(q)])
        if not starts:
            record.update(ik_ok=False, plan_ok=False, reason="no_ik")
            if attempt == restarts:
                return record, []
            continue
        q = starts[0]
        trajectories = []
        ok = True
        for goal in positions[1:]:
            t0 = time.perf_counter()
            result = planner.plan_to_pose(
                q,
                goal,
                frame="tcp",
                tool=grasp.T_tcp_grasped,
                constrained=True,
                tolerance=TOLERANCE_RAD,
                time_budget=time_budget,
            )
            elapsed = time.perf_counter() - t0
            record["queries"].append(
                {
                    "ok": result.ok,
                    "reason": result.reason.value,
                    "time_s": elapsed,
                    "plan_time_s": result.stats.get("plan_time_s"),
                    "max_tilt_rad": result.stats.get("max_tilt_rad"),
                    "duration_s": result.stats.get("duration_s"),
                    "message": result.message,
                    "roadmap_milestones": result.stats.get("roadmap_milestones_after"),
                    "planner": result.stats.get("planner"),
                }
            )
            if not result.ok:
                ok = False
                record["reason"] = result.reason.value
                break
            trajectories.append(result.trajectory)
            q = result.trajectory.positions[-1]
        if ok:
            record.update(ik_ok=True, plan_ok=True, reason="ok")
            return record, trajectories
        record["ik_ok"] = record.get("reason") != "no_ik"
        record["plan_ok"] = False
    return record, []


def dump_trajectory(directory: Path, name: str, robot, traj, tolerance: float) -> None:
    data = {
        "robot": robot.name,
        "urdf": str(Path(robot.urdf_path).resolve()),
        "joint_names": list(traj.joint_names),
        "dt": traj.dt,
        "positions": np.round(traj.positions, 9).tolist(),
        "link": traj.meta.get("link", "tcp"),
        "upright_axis_in_link": list(traj.meta.get("upright_axis_in_link", [1.0, 0.0, 0.0])),
        "tolerance_rad": tolerance,
    }
    (directory / f"{name}.json").write_text(json.dumps(data))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robot", choices=["panda7", "panda8"], default="panda8")
    parser.add_argument("--scenario", type=int, choices=[1, 2], default=1)
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--planner", choices=["auto", "rrtconnect", "prmstar"], default="auto")
    parser.add_argument(
        "--no-line",
        action="store_true",
        help="OMPL only: skip the projected straight line tried first (it answers most bench queries)",
    )
    parser.add_argument("--time-budget", type=float, default=4.0, help="seconds per query (IK retries included)")
    parser.add_argument("--restarts", type=int, default=2, help="scenario 2: restarts from step 1 after a failed step")
    parser.add_argument("--only", type=int, nargs="*", help="run only these trial numbers (debugging)")
    parser.add_argument("--json", type=Path, help="write the figures as JSON here")
    parser.add_argument("--dump", type=Path, help="write every timed trajectory as JSON into this folder")
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error("--trials must be at least 1")

    rng = np.random.default_rng(args.seed)
    robot, world, grasp = build_scene(args.robot)
    planner = MotionPlanner(robot, world, rng=rng, planner=args.planner, line_first=not args.no_line)
    if args.dump:
        args.dump.mkdir(parents=True, exist_ok=True)
    records, tilts = [], []
    n_points = 2 if args.scenario == 1 else 3
    for trial in range(args.trials):
        if args.only and trial not in args.only:
            continue
        rng = np.random.default_rng([args.seed, trial])  # each trial reproducible on its own
        planner.rng = rng
        positions = sample_positions(rng, n_points)
        record, trajectories = run_trial(
            planner, robot, world, grasp, positions, rng, 0 if args.scenario == 1 else args.restarts, args.time_budget
        )
        for k, traj in enumerate(trajectories):
            tilts.append(max_tilt(robot, traj))
            if args.dump:
                dump_trajectory(
                    args.dump, f"{args.robot}_s{args.scenario}_trial{trial:03d}_step{k}", robot, traj, TOLERANCE_RAD
                )
        records.append(record)
        print(
            f"trial {trial:3d}: {record['reason']:<20s} "
            + " ".join(
                f"{q['time_s']:.2f}s"
                + ("" if q["ok"] else f"({q['reason']})")
                + (f"[{q['roadmap_milestones']} milestones]" if q["roadmap_milestones"] is not None else "")
                for q in record["queries"]
            ),
            file=sys.stderr,
            flush=True,
        )

    times = np.array([q["time_s"] for r in records for q in r["queries"]])
    durations = np.array([q["duration_s"] for r in records for q in r["queries"] if q["ok"]])
    planning = np.array([q["plan_time_s"] for r in records for q in r["queries"] if q["plan_time_s"] is not None])
    figures = {
        "robot": args.robot,
        "scenario": args.scenario,
        "trials": len(records),
        "ik_success": float(np.mean([r["ik_ok"] for r in records])),
        "plan_success": float(np.mean([r["plan_ok"] for r in records])),
        "median_plan_time_s": float(np.median(times)) if len(times) else None,
        "p95_plan_time_s": float(np.percentile(times, 95)) if len(times) else None,
        "max_tilt_rad": float(max(tilts)) if tilts else None,
        # beyond the keys: the OMPL part alone, restarts, and the settings used
        "median_ompl_time_s": float(np.median(planning)) if len(planning) else None,
        "median_trajectory_duration_s": float(np.median(durations)) if len(durations) else None,
        "restarts": int(sum(r["restarts"] for r in records)),
        "seed": args.seed,
        "planner": args.planner,
        "line_first": not args.no_line,
        # which answered: the projected straight line (tried first) or the OMPL planner
        "answered_by": {
            name: sum(q.get("planner") == name for r in records for q in r["queries"] if q["ok"])
            for name in sorted({q.get("planner") for r in records for q in r["queries"] if q["ok"]} - {None})
        },
        "failures": {
            reason: sum(r["reason"] == reason for r in records)
            for reason in sorted({r["reason"] for r in records})
            if reason != "ok"
        },
    }
    rows = [
        ("robot", args.robot),
        ("scenario", args.scenario),
        ("trials", len(records)),
        ("IK success", f"{100 * figures['ik_success']:.0f} %"),
        ("plan success", f"{100 * figures['plan_success']:.0f} %"),
        ("median planning time", f"{figures['median_plan_time_s']:.3f} s" if len(times) else "-"),
        ("95th pct planning time", f"{figures['p95_plan_time_s']:.3f} s" if len(times) else "-"),
        ("largest tilt on trajectories", f"{figures['max_tilt_rad']:.4f} rad" if tilts else "-"),
        ("median line + OMPL time", f"{figures['median_ompl_time_s']:.3f} s" if len(planning) else "-"),
        ("median trajectory duration", f"{figures['median_trajectory_duration_s']:.2f} s" if len(durations) else "-"),
        ("restarts (scenario 2)", figures["restarts"]),
        ("answered by", ", ".join(f"{k} {v}" for k, v in figures["answered_by"].items()) or "-"),
        ("failures", figures["failures"] or "none"),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # skip nanobind's leak report at interpreter exit (harmless, see library-notes.md)


if __name__ == "__main__":
    main()
