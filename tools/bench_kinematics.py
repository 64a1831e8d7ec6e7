#!/usr/bin/env python3
"""Kinematics and collision throughput, IK success, and agreement with pybullet, per robot.

    python3 tools/bench_kinematics.py [--robots panda7 panda8] [--trials 500] [--seed 0]
                                      [--lab trees/labs/paper_lab.yaml] [--json OUT]

For each robot: FK + frame Jacobian time (one ``robot.jacobian`` call at the TCP, which
runs pinocchio's forward kinematics too); IK on targets made by FK of random
configurations (success rate, median and 95th percentile time, with the default timeout);
upright targets for a side-grasped vessel over the bench (success, median time), and
transport goals (upright, three solutions, best manipulability first; median time);
the time of a full robot-vs-scene collision check in the lab (``in_collision`` with
self-collision off) and with self-collision on, over random configurations; and the share
of random configurations on which CollisionWorld and pybullet disagree. Times are medians
of single calls. The JSON is
``{"panda7": {"ik_success": ..., "ik_median_ms": ..., "fk_jacobian_us": ..., "collision_check_us": ...}, ...}``
with a few more figures (and the machine) in each robot's entry.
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

from chembt.collision import CollisionWorld  # noqa: E402
from chembt.collision.reference import PybulletReference  # noqa: E402
from chembt.resources import DEFAULT_LAB, tree_file  # noqa: E402
from chembt.robots import ROBOT_NAMES, T_tcp_grasped, load_robot  # noqa: E402
from chembt.world.layout import load_lab  # noqa: E402

# x, y, z bounds (m, base frame) of the upright-grasp targets: over the table in front of the arm
UPRIGHT_VOLUME = (np.array([0.30, -0.35, 0.10]), np.array([0.65, 0.35, 0.40]))


def _median_call_us(fn, inputs, clock=time.perf_counter_ns) -> float:
    """Median time of single calls (us): wall time, or with ``time.thread_time_ns`` this thread's
    CPU time (what the call costs on a shared machine)."""
    times = []
    for x in inputs:
        t = clock()
        fn(x)
        times.append(clock() - t)
    return float(np.median(times) / 1e3)


def bench_robot(name: str, lab, trials: int, seed: int) -> dict:
    robot = load_robot(name)
    rng = np.random.default_rng(seed)
    qs = [robot.random_configuration(rng) for _ in range(max(trials, 1000))]

    fk_jacobian_us = _median_call_us(lambda q: robot.jacobian(q, "tcp"), qs)

    ik_times, reached = [], 0
    for q in qs[:trials]:
        target = robot.fk(q)
        t = time.perf_counter()
        solutions = robot.ik(target, rng=rng)
        ik_times.append(time.perf_counter() - t)
        if solutions:
            T = robot.fk(solutions[0])
            ok = np.linalg.norm(T[:3, 3] - target[:3, 3]) < 1e-5 and robot.within_limits(solutions[0])
            reached += bool(ok)

    # upright targets for a side-grasped 70 mm beaker anywhere over the bench in front of the arm
    tool = T_tcp_grasped(0.035)
    upright_times, upright_reached = [], 0
    for _ in range(trials):
        target = np.eye(4)
        target[:3, 3] = rng.uniform(UPRIGHT_VOLUME[0], UPRIGHT_VOLUME[1])
        t = time.perf_counter()
        solutions = robot.ik(target, "tcp", tool=tool, upright_tolerance=0.1, rng=rng)
        upright_times.append(time.perf_counter() - t)
        upright_reached += bool(solutions) and robot.tilt(solutions[0], "tcp", tool) <= 0.1
    # transport goals as the planner asks for them: upright, 3 solutions, best manipulability first
    manipulability_times = []
    for _ in range(min(trials, 50)):
        target = np.eye(4)
        target[:3, 3] = rng.uniform(UPRIGHT_VOLUME[0], UPRIGHT_VOLUME[1])
        t = time.perf_counter()
        robot.ik(target, "tcp", tool=tool, upright_tolerance=0.1, objective="manipulability", n_solutions=3, rng=rng)
        manipulability_times.append(time.perf_counter() - t)

    scene = CollisionWorld.from_lab(robot, lab, margin=0.0, self_collision=False)
    full = CollisionWorld.from_lab(robot, lab, margin=0.0)
    scene.in_collision(qs[0])
    full.in_collision(qs[0])
    collision_us = _median_call_us(scene.in_collision, qs)
    collision_cpu_us = _median_call_us(scene.in_collision, qs, time.thread_time_ns)
    collision_self_us = _median_call_us(full.in_collision, qs)
    free = [q for q in qs if not full.in_collision(q)]
    collision_free_us = _median_call_us(scene.in_collision, free) if free else float("nan")

    reference = PybulletReference(full)
    try:
        sample = qs[: min(trials, 400)]
        disagree = 0
        for q in sample:
            theirs = reference.scene_contacts(q) | reference.self_contacts(q, full.self_pairs)
            disagree += set(full.contacts(q)) != theirs
    finally:
        reference.close()

    return {
        "ik_success": reached / trials,
        "ik_median_ms": float(np.median(ik_times) * 1e3),
        "ik_p95_ms": float(np.percentile(ik_times, 95) * 1e3),
        "ik_upright_success": upright_reached / trials,
        "ik_upright_median_ms": float(np.median(upright_times) * 1e3),
        "ik_manipulability_median_ms": float(np.median(manipulability_times) * 1e3),
        "fk_jacobian_us": fk_jacobian_us,
        "collision_check_us": collision_us,
        "collision_check_cpu_us": collision_cpu_us,
        "collision_check_free_us": collision_free_us,
        "collision_check_with_self_us": collision_self_us,
        "collision_rate": 1.0 - len(free) / len(qs),
        "pybullet_disagreement": disagree / len(sample),
        "trials": trials,
        "seed": seed,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOT_NAMES), choices=ROBOT_NAMES)
    parser.add_argument("--trials", type=int, default=500, help="IK targets per robot (default 500)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--lab", default=None, help=f"lab layout (default trees/{DEFAULT_LAB})")
    parser.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error("--trials must be at least 1")
    lab = load_lab(args.lab or tree_file(DEFAULT_LAB))
    results = {name: bench_robot(name, lab, args.trials, args.seed) for name in args.robots}

    header = (
        f"{'robot':8s} {'IK ok':>7s} {'IK med':>8s} {'IK p95':>8s} {'upr ok':>7s} {'upr med':>8s} {'manip':>7s} "
        f"{'FK+J':>7s} {'coll':>7s} {'cpu':>7s} {'free':>7s} {'+self':>7s} {'pb diff':>8s}"
    )
    print(header)
    print(
        f"{'':8s} {'%':>7s} {'ms':>8s} {'ms':>8s} {'%':>7s} {'ms':>8s} {'ms':>7s} {'us':>7s} {'us':>7s} {'us':>7s} "
        f"{'us':>7s} {'us':>7s} {'%':>8s}"
    )
    for name, r in results.items():
        print(
            f"{name:8s} {100 * r['ik_success']:7.1f} {r['ik_median_ms']:8.2f} {r['ik_p95_ms']:8.2f} "
            f"{100 * r['ik_upright_success']:7.1f} {r['ik_upright_median_ms']:8.2f} {r['ik_manipulability_median_ms']:7.1f} "
            f"{r['fk_jacobian_us']:7.1f} {r['collision_check_us']:7.1f} {r['collision_check_cpu_us']:7.1f} "
            f"{r['collision_check_free_us']:7.1f} "
            f"{r['collision_check_with_self_us']:7.1f} {100 * r['pybullet_disagreement']:8.2f}"
        )
    print(
        f"(IK targets: FK of {args.trials} random configurations; 'upr': {args.trials} positions over the bench "
        f"{UPRIGHT_VOLUME[0].tolist()}..{UPRIGHT_VOLUME[1].tolist()} m with a side-grasped beaker upright within 0.1 rad, "
        f"any yaw; seed {args.seed}; collision: lab {lab.name}, "
        f"median of single calls over random configurations ('cpu': this thread's CPU time); "
        f"'free': collision-free ones only; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)"
    )
    if args.json:
        machine = {"platform": platform.platform(), "cpus": os.cpu_count(), "load_average_1min": os.getloadavg()[0]}
        for figures in results.values():
            figures["machine"] = machine
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
