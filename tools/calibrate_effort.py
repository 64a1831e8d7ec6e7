#!/usr/bin/env python3
"""Measure what one unit of planning effort costs on this machine (chembt.effort.COST_S).

Each unit is timed in CPU time of the process (and of Fast Downward's subprocesses), so a
loaded machine gives nearly the figures of a quiet one; the reference values in
chembt.effort were measured with this on the 2-core machine. Per unit:

* ``collision``: collision queries of random configurations among the paper bench's devices;
* ``check``: RRTConnect queries there (free space), CPU time of the search less its collision
  queries, divided by its state validity checks (OMPL's own work included);
* ``constraint``: the upright constraint's value and Jacobian (what a projection calls);
* ``ik``: IK queries on reachable targets, CPU time divided by their iterations;
* ``fd_call``, ``fd_atom``, ``fd_task``, ``fd_state``: the children's CPU time of Fast Downward
  calls, fitted by least squares (relative errors, no negative cost) as a cost per call, per atom
  of the problem, per unit of the translated task's size and per evaluated state
  (chembt.tamp.fd.charge_size), over three kinds of problem: planning solubility_nacl on the paper
  bench; the same problems with their sampled objects (poses, grasps, configurations, motions)
  copied 4 and 12 times under new names (what a search that sampled that much more would ground);
  and panda7's NaCl plan on the long bench with ``clear_blockers=False``, where the focused
  planner finds the vessels in the way itself and its problems grow as the old clearing loop's
  did, to some 17 000 atoms, until its budget of 20 s of effort runs out.

    python3 tools/calibrate_effort.py [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from chembt import effort  # noqa: E402
from chembt.collision import CollisionWorld  # noqa: E402
from chembt.errors import NoPlanError  # noqa: E402
from chembt.motion.constraint import UprightAxis  # noqa: E402
from chembt.motion.planner import MotionPlanner  # noqa: E402
from chembt.resources import tree_file  # noqa: E402
from chembt.robots import load_robot  # noqa: E402
from chembt.tamp import PlannerOptions, fd, plan_experiment  # noqa: E402
from chembt.tamp.focused import FocusedPlanner  # noqa: E402
from chembt.tamp.pddl import Atom, Problem  # noqa: E402
from chembt.world.layout import load_lab  # noqa: E402
from chembt.xdl import parse_file  # noqa: E402


class Counting:
    """Counts effort.charge calls by kind while active (the costs charged are unchanged)."""

    def __init__(self):
        self.counts: Counter = Counter()
        self._charge = effort.charge

    def __enter__(self):
        def charge(kind, count=1.0):
            self.counts[kind] += count
            self._charge(kind, count)

        effort.charge = charge
        return self

    def __exit__(self, *exc):
        effort.charge = self._charge


def children_cpu() -> float:
    t = os.times()
    return t.children_user + t.children_system


def calibrate_check(robot, lab, rng, collision_s: float) -> float:
    """CPU time of RRTConnect's search (no simplification, timing or final checks) per checked state,
    beside its collision queries."""
    planner = MotionPlanner(robot, CollisionWorld.from_lab(robot, lab), rng=rng, planner="rrtconnect")
    space = planner._space(False, 0.1)
    cpu = 0.0
    checks = collisions = 0
    for _ in range(60):
        q1, q2 = (robot.random_configuration(rng) for _ in range(2))
        if planner.world.in_collision(q1) or planner.world.in_collision(q2):
            continue
        with Counting() as counting:
            t = time.process_time()
            planner._solve(space, "rrtconnect", q1, [q2], effort.Budget(0.5), False, {})
            cpu += time.process_time() - t
        checks += counting.counts["check"]
        collisions += counting.counts["collision"]
    return (cpu - collisions * collision_s) / max(checks, 1)


def calibrate_collision(robot, lab, rng) -> float:
    """CPU time of one collision query of the arm among the paper bench's devices and vessels."""
    world = CollisionWorld.from_lab(robot, lab)
    qs = [robot.random_configuration(rng) for _ in range(1000)]
    t = time.process_time()
    for q in qs:
        world.in_collision(q)
    return (time.process_time() - t) / len(qs)


def calibrate_constraint(robot, rng) -> float:
    axis = UprightAxis(robot)
    qs = [robot.random_configuration(rng) for _ in range(2000)]
    t = time.process_time()
    for q in qs:
        axis.function(q)
        axis.jacobian(q)
    return (time.process_time() - t) / (2 * len(qs))


def calibrate_ik(robot, rng) -> float:
    targets = [robot.fk(robot.random_configuration(rng), "tcp") for _ in range(200)]
    with Counting() as counting:
        t = time.process_time()
        for T in targets:
            robot.ik(T, "tcp", q_seed=robot.home, n_solutions=2, rng=rng, timeout=0.05)
        cpu = time.process_time() - t
    return cpu / max(counting.counts["ik"], 1)


FD_UNITS = ("fd_call", "fd_atom", "fd_task", "fd_state")
FD_COPIES = (4, 12)
GROWING_BUDGET_S = 20.0


LAB_KINDS = ("vessel", "device", "surface", "reagent")  # the lab's own objects: a long search does not add these


def replicated(problem: Problem, copies: int) -> Problem:
    """``problem`` with its sampled objects (poses, grasps, configurations, motions: all but the lab's vessels,
    devices, surfaces and reagents and the domain's constants) copied ``copies`` times under new names, their
    facts with them, the goal unchanged: the problem of a search that sampled ``copies`` times as much (the
    long bench's clearing loop grew so)."""
    constants = set(problem.domain.constants)
    constants |= {a.args[0] for a in problem.init if a.predicate in LAB_KINDS and a.args}

    def renamed(name: str, copy: int) -> str:
        return name if name in constants else f"{name}-copy{copy}"

    objects, init = list(problem.objects), set(problem.init)
    for copy in range(1, copies):
        objects += [renamed(o, copy) for o in problem.objects if o not in constants]
        init |= {Atom(a.predicate, tuple(renamed(x, copy) for x in a.args)) for a in problem.init if a.args}
    return Problem(problem.name, problem.domain, objects, init, problem.goal)


def calibrate_fd(seed: int) -> dict[str, float | None]:
    """Fast Downward's units, fitted to the children's CPU time of each call (see the module docstring)."""
    calls: list[tuple[float, Counter]] = []
    problems: list[Problem] = []
    solve, plan_goal = fd.solve, FocusedPlanner._plan

    def timed(*args, **kwargs):
        before = children_cpu()
        with Counting() as counting:
            result = solve(*args, **kwargs)
        calls.append((children_cpu() - before, counting.counts))
        return result

    def recorded(self, facts, objects, goal):
        problems.append(Problem("p", self.domain, list(objects), set(facts), goal))
        return plan_goal(self, facts, objects, goal)

    fd.solve = timed  # FocusedPlanner looks fd.solve up when it is made
    FocusedPlanner._plan = recorded  # type: ignore[method-assign]
    try:
        nacl = parse_file(tree_file("solubility_nacl.xdl"))
        lab = load_lab(tree_file("labs/paper_lab.yaml"))
        plan_experiment(nacl, lab, lab.robot.model, seed=seed)
        stages = {"paper bench": len(calls)}
        FocusedPlanner._plan = plan_goal  # type: ignore[method-assign]
        for copies in FD_COPIES:
            for problem in problems:
                timed(problem.domain.text, replicated(problem, copies).pddl())
        stages["copied samples"] = len(calls)
        long_bench, growing = load_lab(tree_file("labs/long_bench.yaml")), PlannerOptions(clear_blockers=False)
        try:
            plan_experiment(nacl, long_bench, "panda7", seed=seed, time_budget=GROWING_BUDGET_S, options=growing)
        except NoPlanError:
            pass  # its problems grew until the budget ran out: what was wanted
        stages["long bench, unaided"] = len(calls)
    finally:
        fd.solve, FocusedPlanner._plan = solve, plan_goal  # type: ignore[method-assign]
    cpu = np.array([c for c, _ in calls])
    units = np.array([[counts[u] for u in FD_UNITS] for _, counts in calls], dtype=float)
    print(
        "fast downward calls (children's CPU s, " + ", ".join(FD_UNITS) + "):",
        [(round(c, 3), *map(int, row)) for c, row in zip(cpu, units)],
    )
    # relative errors (each call weighs alike, small or large), costs kept non-negative: a unit whose
    # fitted cost is negative is dropped and the rest fitted again
    keep = list(range(len(FD_UNITS)))
    while True:
        A = units[:, keep] / cpu[:, None]
        x, *_ = np.linalg.lstsq(A, np.ones_like(cpu), rcond=None)
        if (x >= 0).all() or len(keep) == 1:
            break
        keep.pop(int(np.argmin(x)))
    costs: dict[str, float | None] = dict.fromkeys(FD_UNITS)  # None: these calls cannot tell (dropped from the fit)
    costs.update({FD_UNITS[k]: float(v) for k, v in zip(keep, x)})
    fitted = units @ np.array([costs[u] or 0.0 for u in FD_UNITS])
    error = np.abs(fitted / cpu - 1)
    print(f"fit over {len(cpu)} calls: median |error| {np.median(error):.0%}")
    start = 0
    for stage, end in stages.items():
        print(
            f"  {stage}: {end - start} calls, {cpu[start:end].sum():.1f} s CPU, fitted {fitted[start:end].sum():.1f} s,"
            f" median |error| {np.median(error[start:end]):.0%}"
        )
        start = end
    return costs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    robot = load_robot(lab.robot.model)
    collision = calibrate_collision(robot, lab, rng)
    measured: dict[str, float | None] = {
        "collision": collision,
        "check": calibrate_check(robot, lab, rng, collision),
        "constraint": calibrate_constraint(robot, rng),
        "ik": calibrate_ik(robot, rng),
    }
    measured |= calibrate_fd(args.seed)
    print(json.dumps({"measured_cpu_s": measured, "chembt.effort.COST_S": effort.COST_S}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
