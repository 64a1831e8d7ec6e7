"""The same seed gives the same plan: on a loaded machine, twice in one process, under any PYTHONHASHSEED.

Budgets count effort (chembt.effort), not wall time; OMPL's random generators are seeded from
the planner's own rng for every query; sets are visited in sorted order.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from chembt import effort
from chembt.collision import CollisionWorld
from chembt.motion import MotionPlanner, Reason
from chembt.resources import tree_file
from chembt.robots import load_robot, side_grasp
from chembt.robots.ik import IKProblem
from chembt.tamp import fd, plan_experiment
from chembt.tamp.samplers import reach
from chembt.world.layout import load_lab
from chembt.xdl import parse_file

ROOT = Path(__file__).resolve().parent.parent
OMPL_SEED_ERROR = "Random number generation already started"


@pytest.fixture(scope="module")
def bench():
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    robot = load_robot(lab.robot.model)
    return robot, lab, CollisionWorld.from_lab(robot, lab)


def plan_once(robot, world, seed, q1, q2, **options):
    planner = MotionPlanner(robot, world, rng=seed, planner="rrtconnect", line_first=False)
    return planner.plan_to_config(q1, q2, **options)


def test_same_seed_same_upright_path_twice(bench):
    robot, _, world = bench
    tool = side_grasp(0.035, 0.045).T_tcp_grasped
    ends = []
    for position in ([0.45, -0.2, 0.35], [0.45, 0.2, 0.35]):
        T = np.eye(4)
        T[:3, 3] = position
        found = robot.ik(T, "tcp", q_seed=robot.home, upright_tolerance=0.02, tool=tool, rng=0)
        assert found, f"no upright IK at {position}"
        ends.append(found[0])
    paths = []
    for _ in range(2):
        result = plan_once(robot, world, 5, ends[0], ends[1], constrained=True, tolerance=0.1, time_budget=2.0)
        assert result.ok, result.message
        paths.append(result.path)
    np.testing.assert_allclose(paths[1], paths[0], atol=1e-9, rtol=0)


class Wall:
    """A joint-space wall at |q0| < 0.3 between q0 < 0 and q0 > 0, with a gap at q1 > 1 if asked,
    else none (no path); each query as slow as asked."""

    version = 0

    def __init__(self, delay_s=0.0, gap=False):
        self.delay_s = delay_s
        self.gap = gap
        self.queries = 0

    def in_collision(self, q):
        self.queries += 1
        if self.delay_s:
            time.sleep(self.delay_s)
        return bool(abs(q[0]) < 0.3 and not (self.gap and q[1] > 1.0))


def test_same_seed_same_free_path_twice_in_one_process(bench, capfd):
    """Through a gap in a joint-space wall, which RRTConnect must find by sampling."""
    robot = bench[0]
    q1, q2 = robot.home.copy(), robot.home.copy()
    q1[0], q2[0] = -1.0, 1.0
    first = plan_once(robot, Wall(gap=True), 11, q1, q2, time_budget=2.0)
    again = plan_once(robot, Wall(gap=True), 11, q1, q2, time_budget=2.0)
    other = plan_once(robot, Wall(gap=True), 12, q1, q2, time_budget=2.0)
    assert first.ok and again.ok and other.ok, (first.message, again.message, other.message)
    assert first.path.shape == again.path.shape
    np.testing.assert_allclose(again.path, first.path, atol=1e-9, rtol=0)
    np.testing.assert_allclose(again.trajectory.positions, first.trajectory.positions, atol=1e-9, rtol=0)
    assert first.stats["effort_s"] == again.stats["effort_s"]
    assert other.path.shape != first.path.shape or not np.allclose(other.path, first.path), "the seed is not used"
    assert OMPL_SEED_ERROR not in capfd.readouterr().err


def test_a_budget_counts_effort_not_wall_time(bench):
    """A search that cannot succeed runs until its budget is spent: as many checks on a slow machine."""
    robot = bench[0]
    q1, q2 = robot.home.copy(), robot.home.copy()
    q1[0], q2[0] = -1.0, 1.0
    answers = []
    for delay in (0.0, 2e-4):  # the second machine is several times slower
        world = Wall(delay)
        result = plan_once(robot, world, 4, q1, q2, time_budget=0.05, simplify=False)
        assert result.reason is Reason.NO_PATH, result.message
        assert "of effort" in result.message
        answers.append((world.queries, result.stats["effort_s"]))
    assert answers[0] == answers[1]
    assert answers[0][0] >= 0.05 / effort.COST_S["check"]  # the budget bought that many checks


def test_the_wall_clock_safety_stop_is_an_error_path(bench, monkeypatch):
    robot = bench[0]
    q1, q2 = robot.home.copy(), robot.home.copy()
    q1[0], q2[0] = -1.0, 1.0
    monkeypatch.setattr(effort, "SAFETY_FACTOR", 0.0)
    monkeypatch.setattr(effort, "SAFETY_S", 0.05)
    result = plan_once(robot, Wall(1e-3), 4, q1, q2, time_budget=10.0, simplify=False)
    assert result.reason is Reason.SAFETY_STOP
    assert "wall-clock safety stop" in result.message


def test_ik_is_the_same_on_a_slow_machine(bench, monkeypatch):
    robot = bench[0]
    T = robot.fk(robot.random_configuration(np.random.default_rng(1)), "tcp")
    first = robot.ik(T, "tcp", n_solutions=4, objective="manipulability", rng=2, timeout=0.02)
    iterate = IKProblem.pose_and_jacobian

    def slow(self, q):  # every IK iteration 50 us slower: under a wall-clock timeout, fewer restarts
        time.sleep(5e-5)
        return iterate(self, q)

    monkeypatch.setattr(IKProblem, "pose_and_jacobian", slow)
    again = robot.ik(T, "tcp", n_solutions=4, objective="manipulability", rng=2, timeout=0.02)
    assert len(first) == len(again) > 0
    for a, b in zip(first, again):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_ik_without_an_rng_gives_the_same_solutions_every_time(bench):
    """A call that gives no rng (a run's close look, a grasp re-solved at run time) restarts from seed 0, not from
    the OS's entropy: two runs of one seed had taken different camera motions at the same look."""
    robot = bench[0]
    T = robot.fk(robot.random_configuration(np.random.default_rng(3)), "tcp")
    q_seed = robot.home
    calls = [robot.ik(T, "tcp", q_seed=q_seed, n_solutions=3, timeout=0.05) for _ in range(3)]
    assert len(calls[0]) == 3  # three distinct solutions: random restarts were needed
    for other in calls[1:]:
        assert len(other) == len(calls[0])
        for a, b in zip(calls[0], other):
            np.testing.assert_array_equal(a, b)


def test_a_planner_made_without_an_rng_plans_the_same_every_time(bench):
    """No rng is a fixed default, never the OS's entropy: chembt run's run-time planner was made so for an XDL
    experiment, and two runs of one seed took different camera motions at their first close look."""
    robot = bench[0]
    q1, q2 = robot.home.copy(), robot.home.copy()
    q1[0], q2[0] = -0.8, 0.8
    paths = []
    for _ in range(2):
        planner = MotionPlanner(robot, Wall(gap=True), planner="rrtconnect", line_first=False)
        result = planner.plan_to_config(q1, q2, time_budget=2.0)
        assert result.ok, result.message
        paths.append(result.path)
    assert paths[0].shape == paths[1].shape
    np.testing.assert_array_equal(paths[1], paths[0])


GRIPPER_DOMAIN = """(define (domain gripper) (:requirements :strips)
  (:predicates (room ?r) (ball ?b) (at-robby ?r) (at ?b ?r) (free) (carry ?b))
  (:action move :parameters (?from ?to) :precondition (and (room ?from) (room ?to) (at-robby ?from))
    :effect (and (at-robby ?to) (not (at-robby ?from))))
  (:action pick :parameters (?b ?r) :precondition (and (ball ?b) (room ?r) (at ?b ?r) (at-robby ?r) (free))
    :effect (and (carry ?b) (not (at ?b ?r)) (not (free))))
  (:action drop :parameters (?b ?r) :precondition (and (ball ?b) (room ?r) (carry ?b) (at-robby ?r))
    :effect (and (at ?b ?r) (free) (not (carry ?b)))))
"""


def gripper_problem(balls: int) -> str:
    names = [f"b{i}" for i in range(balls)]
    init = " ".join(f"(ball {b}) (at {b} ra)" for b in names)
    goal = " ".join(f"(at {b} rb)" for b in names)
    return (
        f"(define (problem g) (:domain gripper) (:objects ra rb {' '.join(names)})\n"
        f"  (:init (room ra) (room rb) (at-robby ra) (free) {init})\n  (:goal (and {goal})))\n"
    )


def test_fast_downward_charges_its_effort_and_is_stopped_by_cpu_time():
    before = effort.spent()
    result = fd.solve(GRIPPER_DOMAIN, gripper_problem(3))
    assert result.plan is not None and len(result.plan) == 11
    assert effort.spent() - before >= effort.COST_S["fd_call"]
    # blind search on 30 balls: far more states than one CPU second can expand
    start = time.perf_counter()
    blind = fd.solve(GRIPPER_DOMAIN, gripper_problem(30), timeout_s=1.0, search=("--search", "astar(blind())"))
    assert blind.timed_out and not blind.safety_stopped and blind.plan is None
    assert time.perf_counter() - start < 60.0  # CPU limits, not the wall-clock safety stop, ended it


def focused_plan_in_subprocess(hash_seed: str) -> str:
    code = (
        "import sys; sys.path.insert(0, 'tests')\n"
        "from test_tamp_focused import blocks_world\n"
        "from chembt.tamp.focused import FocusedPlanner\n"
        "from chembt.tamp.pddl import Atom\n"
        "domain, streams, objects, init, _ = blocks_world(seed=3)\n"
        "planner = FocusedPlanner(domain, streams, objects)\n"
        "plan = planner.solve(init, Atom('in', ('a', 'goal'))).plan\n"
        "print([(name, [(a, planner.value(a)) for a in args]) for name, args in plan])\n"
    )
    env = dict(os.environ, PYTHONHASHSEED=hash_seed)
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.strip().splitlines()[0]


def test_focused_plan_does_not_depend_on_pythonhashseed():
    plans = {focused_plan_in_subprocess(h) for h in ("1", "2", "3")}
    assert len(plans) == 1, plans


# ---------------------------------------------------------------- whole experiments (slow)


def plan_signature(data: dict) -> tuple[list, list]:
    """A plan's actions (names and arguments, as JSON) and their trajectories' waypoints."""
    actions, trajectories = [], []

    def visit(item):
        if item.get("type") == "loop":
            for child in item["body"]:
                visit(child)
            visit(item["until"])
            return
        actions.append(json.dumps({k: v for k, v in item.items() if k != "trajectory"}, sort_keys=True))
        if "trajectory" in item:
            trajectories.append(np.asarray(item["trajectory"]["positions"], dtype=float))

    for goal in data["goals"]:
        for item in goal["items"]:
            visit(item)
    return actions, trajectories


def assert_same_plan(a: dict, b: dict, what: str) -> None:
    actions_a, trajectories_a = plan_signature(a)
    actions_b, trajectories_b = plan_signature(b)
    assert actions_a == actions_b, f"{what}: the actions differ"
    assert len(trajectories_a) == len(trajectories_b)
    for k, (ta, tb) in enumerate(zip(trajectories_a, trajectories_b)):
        assert ta.shape == tb.shape, f"{what}: trajectory {k} has {len(tb)} samples, not {len(ta)}"
        np.testing.assert_allclose(tb, ta, atol=1e-9, rtol=0, err_msg=f"{what}: trajectory {k}")


class BusyCores:
    """A busy loop on every core while the block runs (what another user's work does to us)."""

    def __enter__(self):
        loop = "while True: pass"
        self.procs = [subprocess.Popen([sys.executable, "-c", loop]) for _ in range(os.cpu_count() or 2)]
        return self

    def __exit__(self, *exc):
        for proc in self.procs:
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_same_seed_same_plan_on_a_loaded_machine_and_under_any_hash_seed(tmp_path):
    experiment = parse_file(tree_file("solubility_nacl.xdl"))
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    quiet = plan_experiment(experiment, lab, "panda8", seed=0).to_json()
    with BusyCores():
        loaded = plan_experiment(experiment, lab, "panda8", seed=0).to_json()
    assert_same_plan(quiet, loaded, "loaded machine")
    for hash_seed in ("1", "2"):
        out = tmp_path / f"plan-{hash_seed}.json"
        env = dict(os.environ, PYTHONHASHSEED=hash_seed)
        command = [sys.executable, "-m", "chembt", "plan", str(tree_file("solubility_nacl.xdl"))]
        command += ["--robot", "panda8", "--seed", "0", "--quiet", "--out", str(out)]
        done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        assert OMPL_SEED_ERROR not in done.stderr
        assert_same_plan(quiet, json.loads(out.read_text()), f"PYTHONHASHSEED={hash_seed}")


def test_a_cold_reach_cache_spends_no_planning_effort(tmp_path, monkeypatch):
    """The arm's reach is computed once per machine (IK restarts, self-collision checks) and cached: whether
    the cache was warm or cold must not change what a plan's budget has left."""
    robot = load_robot("panda7")
    monkeypatch.setattr(reach, "_cache_file", lambda _robot: tmp_path / "reach.json")
    reach._reach.cache_clear()
    try:
        before = effort.spent_ns()
        cold = reach.side_grasp_reach(robot, 0.05)
        assert effort.spent_ns() == before
        assert (tmp_path / "reach.json").is_file() and cold.outer_m > cold.inner_m > 0
    finally:
        reach._reach.cache_clear()


RUN_KEYS_THAT_DIFFER = {
    "id",
    "parent",
    "path",
    "wall_s",
    "wall_time_s",
    "elapsed_wall_s",
    "planning_time_s",
    "fd_time_s",
}
"""Event fields that name the run (node ids, the record's own paths) or time it on the wall clock."""


def run_events(record: Path) -> list[str]:
    """The record's events as comparable lines: what happened and when on the run's clock, not wall time."""

    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k not in RUN_KEYS_THAT_DIFFER and "wall" not in k}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    lines = (json.loads(line) for line in (record / "events.jsonl").read_text().splitlines())
    return [json.dumps(strip(e), sort_keys=True) for e in lines if e.get("kind") != "plan"]


@pytest.mark.slow
def test_same_seed_same_run_in_two_processes(tmp_path):
    """Two processes run one XDL experiment with one seed: the same events, motion for motion, through the
    look-around, the plan and the first close look before a grasp (at about 49 s on the run's clock; the run-time
    planner that moves the camera was seeded from the OS's entropy, and the camera's motions differed there)."""
    records = []
    for name in ("first", "second"):
        record = tmp_path / name
        command = [sys.executable, "-m", "chembt", "run", str(tree_file("solubility_alum.xdl")), "--robot", "panda7"]
        command += ["--seed", "0", "--record", str(record), "--max-sim-time", "60"]
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert done.returncode == 4, done.stderr[-2000:]  # stopped by --max-sim-time, safely
        records.append(run_events(record))
    first, second = records
    looks = [e for e in first if '"refine"' in e]
    assert looks, "the run did not reach a close look before a grasp: the test no longer covers it"
    for k, (a, b) in enumerate(zip(first, second)):
        assert a == b, f"event {k}: {a[:300]} != {b[:300]}"
    assert len(first) == len(second)
