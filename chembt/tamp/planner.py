"""The paper's algorithm 1: plan an experiment goal after goal in the chemlab domain.

For each intermediate goal (chembt.tamp.goals) the focused planner finds actions and
continuous bindings from the scene as it is; the plan's effects then update the scene
(where each vessel stands, where the arm is, what each vessel holds) before the next goal.
A loop's body is planned once, from the pose the loop's observation leaves the arm in, and
required to end where it began (arm at that view, every vessel back where it stood), so
that the behaviour tree can run it again and again unchanged.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from chembt import effort
from chembt.bt.registry import Registry, discover
from chembt.errors import Diagnostic, InputError, Location, NoPlanError
from chembt.plan import Action, Goal, Item, Loop, Plan
from chembt.resources import domain_file
from chembt.robots import load_robot
from chembt.robots.robot import Robot
from chembt.tamp.focused import FocusedOptions, FocusedPlanner
from chembt.tamp.goals import EVENT_PREDICATES, FOCUS_PREDICATES, LoopGoal, Names, StepGoal, goals_from_experiment
from chembt.tamp.pddl import And, Atom, Domain, Not, parse_domain
from chembt.tamp.reachability import check_reachable
from chembt.tamp.samplers import MOTION_BUDGET_S, ChemlabSamplers, Conf, Pose, Scene
from chembt.tamp.streams import load_streams, wire
from chembt.world.binding import bind
from chembt.world.layout import Lab
from chembt.xdl.model import Experiment

DOMAIN = "chemlab/domain.pddl"
STREAMS = "chemlab/streams.pddl"
SCENE_PREDICATES = {
    "vessel",
    "movable",
    "device",
    "scale",
    "balance",
    "stirrer",
    "heater",
    "reagent",
    "surface",
    "pose",
    "supported",
    "conf",
    "freeconf",
    "graspconf",
    "grasp",
    "viewconf",
}
"""Facts kept when stream results are *not* reused across goals: types, and what the scene's objects are."""
WEIGH_BUDGET_S = 30.0
"""The most planning time the stock's trip onto the balance may take before the solid is
weighed by its pour's reading instead (a balance with no room fails much sooner). Twice
that (60 s) let panda7 carry the alum beaker upright from 0.8 m away when alone on the
machine (39-45 s, seeds 0 and 4), but not with two runs sharing the 2 cores (seed 0 still
fell back, after 65 s of planning): the upright carry must rise over the hotplate, where
the goal's turned-over wrist is pinned at its joint 5 limit."""


@dataclass
class PlannerOptions:
    """The planner's optimisations, each of which tools/bench_planning.py switches off in turn."""

    reuse_streams: bool = True  # keep grasps, IK, motions and tests from earlier goals
    cheap_streams_first: bool = True  # evaluate grasps and IK before motions
    algorithm: str = "focused"  # or "incremental" (every stream instance evaluated up front)
    one_step: bool = True  # no Fast Downward call for a goal that holds or needs one action (stir, observe)
    prune_confs: bool = True  # hide configurations and motions of vessels the goal does not touch
    clear_blockers: bool = True  # move vessels in the way of a grasp first, as goals of their own
    initial_complexity: int = 4
    motion_budget_s: float = MOTION_BUDGET_S


@dataclass
class _Context:
    experiment: Experiment
    lab: Lab
    robot: Robot
    names: Names
    scene: Scene
    samplers: ChemlabSamplers
    domain: Domain
    streams: list
    options: PlannerOptions
    deadline: effort.Budget  # the whole plan's, in nominal seconds of effort
    planner: FocusedPlanner | None = None
    state: set = field(default_factory=set)
    stats: dict = field(default_factory=dict)
    registry: Registry = field(default_factory=Registry)  # the skills whose manifests bind the PDDL actions


def plan_experiment(
    experiment,
    lab,
    robot_name: str,
    seed: int = 0,
    time_budget: float = 120.0,
    options: PlannerOptions | None = None,
    poses: dict | None = None,
    registry: Registry | None = None,
    goals_of=goals_from_experiment,
) -> Plan:
    """Plan every step of ``experiment`` in ``lab`` for robot ``robot_name``.

    ``poses`` (vessel id -> 4x4 bottom-centre pose, e.g. from perception) override the
    layout's nominal poses. Raises InputError for steps or labs it cannot plan and
    NoPlanError (naming the goal and the streams' last reasons) when no plan is found
    within ``time_budget`` nominal seconds of planning effort (chembt.effort: not wall time,
    so that a seed plans the same way on any load). ``registry``: the skills whose manifests bind the PDDL
    actions and bring domain fragments (default: those discovered); ``goals_of(experiment,
    binding, names)``: the goals to plan (default: the XDL steps' goals).
    """
    start = time.perf_counter()
    budget = effort.Budget(time_budget)
    options = options or PlannerOptions()
    binding = bind(experiment, lab)
    robot = load_robot(robot_name)
    names = Names()
    goals = goals_of(experiment, binding, names)
    scene = Scene.from_lab(lab, robot.home, poses)
    samplers = ChemlabSamplers(robot, lab, scene, rng=seed, motion_budget_s=options.motion_budget_s)
    check_reachable(samplers.model, binding)  # a bench the arm cannot serve: exit 3 now, not after minutes of sampling
    registry = registry if registry is not None else discover()
    domain = domain_with_fragments(domain_file(DOMAIN), registry)
    streams = load_streams(domain_file(STREAMS), *wire(samplers.providers()))
    ctx = _Context(
        experiment,
        lab,
        robot,
        names,
        scene,
        samplers,
        domain,
        streams,
        options,
        budget,
        registry=registry,
    )
    objects, ctx.state = _initial_problem(ctx, binding)
    ctx.planner = _new_planner(ctx, objects)
    plan = Plan(experiment=str(experiment.path), lab=lab.name, robot=robot_name, seed=seed)
    goal_times = []
    weighings = {}
    for goal in goals:
        t0 = time.perf_counter()
        if isinstance(goal, LoopGoal):
            plan.goals.extend(_plan_loop(ctx, goal))
        elif goal.action == "weigh" and goal.weighing is not None:
            plan.goals.extend(_plan_weighing(ctx, goal))
        else:
            plan.goals.extend(_clear_the_way(ctx, goal))
            plan.goals.append(
                Goal(
                    goal.step,
                    goal.description,
                    _items(_solve(ctx, goal.atoms + _staying(ctx, goal), goal, _label(ctx, goal))),
                )
            )
        if isinstance(goal, StepGoal) and goal.weighing is not None:
            weighings[goal.weighing.reagent] = goal.weighing.summary(names)
        goal_times.append(round(time.perf_counter() - t0, 3))
    stats = dict(ctx.stats)
    if weighings:
        stats["solute_weighing"] = weighings
    stats.update({k: round(v, 4) if isinstance(v, float) else v for k, v in samplers.stats.items()})
    stats["goal_times_s"] = goal_times
    picked = {a.args["vessel"] for a in plan.actions() if a.name == "pick"}
    stocks = {a.args["vessel"] for a in plan.actions() if a.name in ("pour", "weigh")}  # moved for their own sake
    stats["blockers_moved"] = sorted((picked & samplers.blockers) - stocks)
    stats["planning_time_s"] = round(time.perf_counter() - start, 3)
    stats["planning_effort_s"] = round(budget.used(), 3)
    stats["options"] = {k: v for k, v in options.__dict__.items()}
    plan.stats = stats
    return plan


# ------------------------------------------------------------------ the initial problem


def _initial_problem(ctx: _Context, binding) -> tuple[dict, set[Atom]]:
    names, lab = ctx.names, ctx.lab
    objects: dict = {}
    facts: set[Atom] = {Atom("handempty"), Atom("canmove")}
    table = names.name("surface", "table")
    objects[table] = "table"
    facts.add(Atom("surface", (table,)))
    roles = {"hotplate": "heater", "stirrer": "stirrer", "scale": "scale", "balance": "scale"}
    for did, device in lab.devices.items():
        n = names.name("device", did)
        objects[n] = did
        facts.add(Atom("device", (n,)))
        for role in device.roles:
            if role in roles:
                facts.add(Atom(roles[role], (n,)))
        if "balance" in device.roles:  # a scale too, and the one solids are weighed by difference on
            facts.add(Atom("balance", (n,)))
    for vid, vessel in lab.vessels.items():
        n = names.name("vessel", vid)
        objects[n] = vid
        facts.add(Atom("vessel", (n,)))
        if vid in ctx.samplers.movable:
            facts.add(Atom("movable", (n,)))
        p = f"p0_{n}"
        objects[p] = Pose(vid, ctx.scene.poses[vid])
        support = table if vessel.support == "table" else names.name("device", vessel.support)
        facts |= {Atom("pose", (n, p)), Atom("atpose", (n, p)), Atom("supported", (n, p, support))}
    for reagent, stock in binding.reagents.items():
        r = names.name("reagent", reagent)
        objects[r] = reagent
        facts |= {Atom("reagent", (r,)), Atom("contains", (names.name("vessel", stock), r))}
    objects["q0"] = Conf(ctx.scene.q, "start")
    facts |= {Atom("conf", ("q0",)), Atom("freeconf", ("q0",)), Atom("atconf", ("q0",))}
    return objects, facts


def _new_planner(ctx: _Context, objects: dict) -> FocusedPlanner:
    opts = ctx.options
    focused = FocusedOptions(
        time_budget_s=max(1.0, ctx.deadline.left()),
        initial_complexity=opts.initial_complexity,
        cheap_streams_first=opts.cheap_streams_first,
        algorithm=opts.algorithm,
        one_step=opts.one_step,
    )
    return FocusedPlanner(
        ctx.domain,
        ctx.streams,
        objects,
        focused,
        discover=lambda: _blocker_facts(ctx),
        relevant=_relevant_facts if opts.prune_confs else None,
    )


def _relevant_facts(facts: set[Atom], goal) -> set[Atom]:
    """Drop configurations (and the motions between them) that this goal cannot need.

    Vessels that are not active in this goal do not move, so their grasp configurations
    are no use; nor are pour poses of pours the goal does not make, or views of vessels
    it does not look at. What is kept: the arm's configuration now, the goal's own
    objects, and the configurations of the active, pourable and observable vessels.
    Without this, every configuration ever sampled would be connected to every other by
    an optimistic motion, and the problem grows quadratically goal after goal.
    """
    by: dict[str, list[Atom]] = {}
    for atom in facts:
        by.setdefault(atom.predicate, []).append(atom)
    active = {a.args[0] for a in by.get("active", ())}
    pourable = {a.args for a in by.get("pourable", ())}
    observable = {a.args[0] for a in by.get("observable", ())}
    keep = {a.args[0] for a in by.get("atconf", ())}
    keep |= {x for a in _goal_atoms(goal) for x in a.args}
    keep |= {x for a in by.get("kin", ()) if a.args[0] in active for x in a.args[3:5]}
    keep |= {a.args[4] for a in by.get("pourconf", ()) if (a.args[0], a.args[2]) in pourable}
    keep |= {a.args[2] for a in by.get("viewconf", ()) if a.args[0] in observable}
    confs = {a.args[0] for a in by.get("conf", ())}
    dropped = confs - keep
    trajs = {a.args[1] for p in ("freemotion", "holdingmotion") for a in by.get(p, ())}
    trajs |= {a.args[5] for a in by.get("kin", ())}
    kept_trajs = {
        a.args[1]
        for p in ("freemotion", "holdingmotion")
        for a in by.get(p, ())
        if a.args[0] in keep and a.args[2] in keep
    }
    kept_trajs |= {a.args[5] for a in by.get("kin", ()) if a.args[3] in keep and a.args[4] in keep}
    dropped |= trajs - kept_trajs
    if not dropped:
        return facts
    return {a for a in facts if not dropped.intersection(a.args)}


def _goal_atoms(goal) -> list[Atom]:
    if isinstance(goal, Atom):
        return [goal]
    return [a for part in getattr(goal, "parts", ()) for a in _goal_atoms(part)]


def _clearing_goals(ctx: _Context, goal: StepGoal) -> list[StepGoal]:
    """Goals that move vessels out of the way of the vessel this goal must pick up.

    When every grasp of the stock vessel runs into other vessels, the planner would find
    out only after many rounds of failed samples; asking first (a few IK queries) and
    making "that vessel stands elsewhere, hand empty" a goal of its own keeps each problem
    small. The focused planner still finds blockers by itself (collision tests) when this
    check misses one.
    """
    if not ctx.options.clear_blockers:
        return []
    out = []
    for atom in goal.focus:
        if atom.predicate != "active":
            continue
        stock = ctx.names.ident(atom.args[0])
        blockers = ctx.samplers.obstruction(stock)
        if blockers:
            ctx.samplers.keep_clear.add(stock)
        for blocker in sorted(blockers):
            n = ctx.names.name("vessel", blocker)
            here = next(a for a in ctx.state if a.predicate == "atpose" and a.args[0] == n)
            out.append(
                StepGoal(
                    goal.step,
                    f"move {blocker} out of the way of {stock}",
                    [Atom("handempty"), Not(here)],
                    "place",
                    {"clears_the_way_to": stock},
                    goal.line,
                    [Atom("active", (n,)), Atom("blocker", (n,))],
                )
            )
    return out


def _clear_the_way(ctx: _Context, goal: StepGoal) -> list[Goal]:
    """The plans of the goals that move vessels out of the way of this goal's stocks (:func:`_clearing_goals`), in turn.

    While one is moved, its placements leave approaches free to the stocks and to the blockers still to be
    moved (ChemlabSamplers.serve): set down where only the hand's corridor is clear, a blocker can stand
    in the way of the arm's own links to the next (panda7 on the long bench: the ethanol beaker moved
    short of the sugar, every approach to the sugar then met it, and the loop of moving both never ended)."""
    clearings = _clearing_goals(ctx, goal)
    if not clearings:
        return []
    moved = [ctx.names.ident(c.focus[0].args[0]) for c in clearings]
    stocks = {c.params["clears_the_way_to"] for c in clearings}
    out = []
    try:
        for i, clearing in enumerate(clearings):
            ctx.samplers.serve(frozenset(stocks | set(moved[i + 1 :])), frozenset(moved[i:]))
            out.append(
                Goal(
                    goal.step,
                    clearing.description,
                    _items(_solve(ctx, clearing.atoms, clearing, _label(ctx, clearing))),
                )
            )
    finally:
        ctx.samplers.serve()
    return out


def _plan_weighing(ctx: _Context, goal: StepGoal) -> list[Goal]:
    """A reading of a solid's stock on the balance, before or after its pour.

    Before: the stock is carried onto a free spot of the balance and read. When that
    cannot be planned (no room on the balance, nothing reaches it) the solid is weighed by
    its pour's reading instead, as before there was a balance: the plan's stats say so.
    After: read where the pour left it (back on its spot), unless the first was given up.
    """
    weighing = goal.weighing
    if weighing.balance is None:
        return []
    label = _label(ctx, goal)
    if goal.params["key"].endswith(":after"):
        return [Goal(goal.step, goal.description, _items(_solve(ctx, goal.atoms, goal, label)))] + _put_back(ctx, goal)
    state, scene_poses, q = set(ctx.state), {k: v.copy() for k, v in ctx.scene.poses.items()}, ctx.scene.q.copy()
    weighing.home = next(
        (a for a in sorted(state, key=str) if a.predicate == "atpose" and a.args[0] == weighing.stock), None
    )
    weighing.standing = tuple(a for a in _standing_on(state, weighing.balance) if a.args[0] != weighing.stock)
    out = []
    try:
        out.extend(_clear_the_way(ctx, goal))
        out.append(
            Goal(goal.step, goal.description, _items(_solve(ctx, goal.atoms, goal, label, budget_s=WEIGH_BUDGET_S)))
        )
    except NoPlanError as exc:
        if ctx.deadline.left() <= 0:
            raise
        ctx.state = state  # as if never tried: the pour plans from where things were
        ctx.scene.poses.update(scene_poses)
        ctx.scene.q = q
        ctx.samplers.scene_updated()
        weighing.balance = None
        reasons = getattr(exc, "reasons", None) or {}
        why = (
            reasons.get("sample-placement-on")
            or "; ".join(f"{k}: {v}" for k, v in sorted(reasons.items()))
            or str(exc).splitlines()[0]
        )
        weighing.why = f"no plan to set {ctx.names.ident(weighing.stock)} on the balance: {why}"
        return []
    return out


def _standing_on(state, device: str) -> list[Atom]:
    """The atpose atoms of the vessels standing on ``device`` (a PDDL name) in ``state``."""
    on = {(a.args[0], a.args[1]) for a in state if a.predicate == "supported" and a.args[2] == device}
    return [a for a in sorted(state, key=str) if a.predicate == "atpose" and (a.args[0], a.args[1]) in on]


def _put_back(ctx: _Context, goal: StepGoal) -> list[Goal]:
    """The weighed stock goes back where it stood before, out of the way of what the balance weighs next
    (the water beaker beside it is carried to the dish in every round of a solubility loop), and a vessel
    that had to leave the balance to make room goes back onto it (the water is weighed by difference there).
    Where that cannot be planned it stays where it is (the stock on the balance is a standing load; a water
    beaker off the balance is weighed by the pours' readings); the plan's stats say why."""
    weighing = goal.weighing
    home = getattr(weighing, "home", None)
    out: list[Goal] = []
    if home is not None and home not in ctx.state:
        stock = ctx.names.ident(weighing.stock)
        back = StepGoal(
            goal.step,
            f"put {stock} back where it stood",
            [home, Atom("handempty")],
            "place",
            {},
            goal.line,
            [Atom("active", (weighing.stock,))],
        )
        planned, why = _try_put_back(ctx, back)
        if planned is None:
            weighing.left_on_balance = why
            return out
        out.append(planned)
    for there in weighing.standing:
        if there in ctx.state:
            continue
        vessel = ctx.names.ident(there.args[0])
        back = StepGoal(
            goal.step,
            f"put {vessel} back on {ctx.names.ident(weighing.balance)}",
            [there, Atom("handempty")],
            "place",
            {},
            goal.line,
            [Atom("active", (there.args[0],))],
        )
        planned, why = _try_put_back(ctx, back)
        if planned is None:
            weighing.left_off_balance = f"{vessel}: {why}"
        else:
            out.append(planned)
    return out


def _try_put_back(ctx: _Context, back: StepGoal) -> tuple[Goal | None, str]:
    """The plan of one put-back goal, or None and the reason when it cannot be planned within its budget."""
    try:
        return Goal(
            back.step,
            back.description,
            _items(_solve(ctx, back.atoms, back, _label(ctx, back), budget_s=WEIGH_BUDGET_S)),
        ), ""
    except NoPlanError as exc:
        if ctx.deadline.left() <= 0:
            raise
        return None, str(exc).splitlines()[0]


def _staying(ctx: _Context, goal: StepGoal) -> list[Atom]:
    """A pour weighed by difference puts its stock back where it was read (its spot on the balance)."""
    if goal.action != "pour" or goal.weighing is None or goal.weighing.balance is None:
        return []
    stock = goal.weighing.stock
    return [a for a in sorted(ctx.state, key=str) if a.predicate == "atpose" and a.args[0] == stock]


def _blocker_facts(ctx: _Context) -> set[Atom]:
    """Vessels a collision test found in the way: the robot may now move them aside."""
    facts = set()
    for vid in ctx.samplers.blockers:
        n = ctx.names.name("vessel", vid)
        facts |= {Atom("active", (n,)), Atom("blocker", (n,))}
    return facts


def _label(ctx: _Context, goal) -> str:
    where = f"{ctx.experiment.path}:{goal.line}" if goal.line else str(ctx.experiment.path)
    return f"step {goal.step + 1} ({goal.description}) at {where}"


# ------------------------------------------------------------------ planning one goal


def _items(actions: list[Action]) -> list[Item]:
    """A goal's items from planned actions (a list[Action] is not a list[Item] to the type checker)."""
    return [*actions]


def _solve(
    ctx: _Context, atoms: list[Atom | Not], goal: StepGoal | None, label: str, budget_s: float | None = None
) -> list[Action]:
    """Plan from the current state to ``atoms`` (within ``budget_s`` when given); update the state and the scene; return actions."""
    remaining = ctx.deadline.left()
    if remaining <= 0:
        raise NoPlanError(f"no plan for {label}: the planning time budget ran out before this goal")
    state = {a for a in ctx.state if a.predicate not in EVENT_PREDICATES and a.predicate not in FOCUS_PREDICATES}
    state |= set(goal.focus) if goal is not None else set()
    formula = And(tuple(atoms))
    planner = ctx.planner
    if not ctx.options.reuse_streams:  # forget what the streams found, but not what the scene is
        fluents = ctx.domain.fluents() | set(EVENT_PREDICATES) | set(FOCUS_PREDICATES)
        state = {a for a in state | planner.evaluated if a.predicate in SCENE_PREDICATES or a.predicate in fluents}
        planner = ctx.planner = _new_planner(ctx, dict(planner.values))
    planner.options.time_budget_s = remaining if budget_s is None else min(remaining, budget_s)
    solution = planner.solve(state, formula, label)
    for key, value in solution.stats.items():
        if isinstance(value, (int, float)) and not key.startswith("complexity"):
            ctx.stats[key] = round(ctx.stats.get(key, 0) + value, 4)
    ctx.state = {a for a in solution.final_state if a.predicate not in EVENT_PREDICATES or a in atoms}
    ctx.state = {a for a in ctx.state if a.predicate not in FOCUS_PREDICATES}
    actions = [_to_action(ctx, name, args, goal) for name, args in solution.plan]
    _update_scene(ctx, solution.plan, goal)
    return actions


def _plan_loop(ctx: _Context, goal: LoopGoal) -> list[Goal]:
    """A reference observation, then a body that ends where it began, then the observation."""
    until = goal.until
    label = _label(ctx, goal)
    reference = _solve(ctx, until.atoms, until, f"{label}: reference observation")
    start = {a for a in ctx.state if a.predicate in ("atconf", "atpose")}
    body: list[Action] = []
    for part in goal.body:
        body.extend(_solve(ctx, part.atoms, part, f"{label}: {part.description}"))
    body.extend(_solve(ctx, sorted(start, key=str) + [Atom("handempty")], None, f"{label}: back to the view"))
    observe = _solve(ctx, until.atoms, until, f"{label}: {until.description}")
    if not observe or observe[-1].name != until.action:
        raise NoPlanError(f"no plan for {label}: the loop's observation did not end the body")
    body.extend(observe[:-1])
    loop = Loop(body=body, until=observe[-1], max_iterations=goal.max_iterations, name=goal.description)
    return [
        Goal(goal.step, f"{goal.description}: reference observation", _items(reference)),
        Goal(goal.step, goal.description, [loop]),
    ]


# ------------------------------------------------------------------ plan actions


def _to_action(ctx: _Context, name: str, args: tuple[str, ...], goal: StepGoal | None) -> Action:
    """The plan action of one PDDL step, bound as the skill's manifest says (``SkillManifest.pddl``).

    The step's own parameters (a pour's target mass, a stir's speed) go to the action whose skill the
    goal names, or to an action that achieves the goal's event fact in its stead (a plugin's action),
    as far as its skill's manifest takes them.
    """
    entry = ctx.registry.find(name)
    if entry is None or entry.cls.manifest.pddl is None:
        why = (
            "no skill implements it"
            if entry is None
            else f"skill {entry.name} declares no PddlBinding (SkillManifest(pddl=...))"
        )
        raise InputError(f"PDDL action {name}: {why}; skills: {', '.join(ctx.registry.names()) or 'none'}")
    manifest = entry.cls.manifest
    schema = ctx.domain.actions[name]
    bound = {param: _object_value(ctx, obj) for param, obj in zip(schema.parameters, args)}
    where = f"skill {manifest.name}: PDDL binding of {name}"
    action_args = {key: _plan_data(_bound_value(expr, bound, where)) for key, expr in manifest.pddl.args.items()}
    trajectory = _bound_value(manifest.pddl.trajectory, bound, where) if manifest.pddl.trajectory is not None else None
    first = goal.atoms[0] if goal is not None and goal.atoms else None  # the fact a goal achieves comes first
    achieves = goal is not None and (
        goal.action == name or isinstance(first, Atom) and any(a.predicate == first.predicate for a in schema.add)
    )
    if achieves:  # the parameters its skill takes (a goal's own notes, such as what a clearing is for, stay with it)
        action_args |= {k: v for k, v in goal.params.items() if k in manifest.parameters}
    return Action(name, action_args, trajectory)


def _object_value(ctx: _Context, obj: str):
    """A PDDL argument as Python: a lab object's or reagent's id, else the stream value it names."""
    ident = ctx.names.ident(obj)
    return ident if ident != obj else ctx.planner.values.get(obj, obj)


def _bound_value(expr, bound: dict, where: str):
    """``"?x"``, ``"?x.attr[.attr]"`` or a callable of the bound arguments, evaluated."""
    if callable(expr):
        return expr(bound)
    head, *attrs = str(expr).split(".")
    if head not in bound:
        raise InputError(f"{where}: {expr!r} names no parameter of the action (parameters: {', '.join(bound)})")
    value = bound[head]
    for attr in attrs:
        value = getattr(value, attr)
    return value


def _plan_data(value):
    """A bound value as plan JSON: stream values by their ``to_json``, arrays as rounded lists."""
    if hasattr(value, "to_json"):
        return value.to_json()
    if isinstance(value, np.ndarray):
        return np.round(value, 6).tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def domain_with_fragments(base: str | Path, registry: Registry):
    """The base domain with every skill's PDDL fragment merged in (``PddlBinding.fragment``).

    A fragment file holds ``(:predicates ...)`` and ``(:action ...)`` sections, written as
    in a domain: its predicates join the base's, its actions are added (a name the domain
    has already is an error naming the fragment). Errors name the fragment's file.
    """
    base = Path(base)
    text = base.read_text()
    predicates: list[str] = []
    actions: list[str] = []
    sources = [str(base)]
    for entry in sorted(registry.entries.values(), key=lambda e: e.name):
        binding = entry.cls.manifest.pddl
        if binding is None or not binding.fragment:
            continue
        path = fragment_path(entry.cls, binding.fragment)
        try:
            fragment = path.read_text()
        except OSError as exc:
            raise InputError(
                Diagnostic(
                    Location(file=str(path)), f"skill {entry.name}: cannot read its PDDL fragment: {exc.strerror}"
                )
            ) from None
        for head, body, line in _sections(fragment):
            if head == ":predicates":
                predicates.append(body[len("(:predicates") : -1])
            elif head == ":action":
                actions.append(body)
            else:
                raise InputError(
                    Diagnostic(
                        Location(file=str(path), line=line),
                        f"a PDDL fragment holds (:predicates ...) and (:action ...) only, not {head}",
                    )
                )
        sources.append(str(path))
    domain = parse_domain(text, str(base))
    if not predicates and not actions:
        return domain
    taken = [name for name in map(_action_name, actions) if name in domain.actions]
    if taken:
        raise InputError(
            f"PDDL fragments ({', '.join(sources[1:])}) redefine the base domain's action(s) {', '.join(taken)}"
        )
    return parse_domain(_merge(text, predicates, actions), " + ".join(sources))


def fragment_path(cls: type, fragment: str) -> Path:
    """A skill's fragment file: absolute, or beside the module that defines the skill."""
    path = Path(fragment)
    if path.is_absolute():
        return path
    module = sys.modules.get(cls.__module__)
    folder = Path(module.__file__).parent if module is not None and getattr(module, "__file__", None) else Path.cwd()
    return folder / path


def _sections(text: str):
    """(head, text, line) of each top-level parenthesised section of ``text`` (comments skipped)."""
    depth, start, line, start_line, i = 0, None, 1, 1, 0
    while i < len(text):
        c = text[i]
        if c == ";":
            while i < len(text) and text[i] != "\n":
                i += 1
            continue
        if c == "\n":
            line += 1
        elif c == "(":
            if depth == 0:
                start, start_line = i, line
            depth += 1
        elif c == ")":
            depth -= 1
            if depth == 0 and start is not None:
                body = text[start : i + 1]
                yield body[1:].split(None, 1)[0].lower(), body, start_line
                start = None
        i += 1


def _action_name(section: str) -> str:
    parts = section[1:].split(None, 2)
    return parts[1] if len(parts) > 1 else ""


def _merge(text: str, predicates: list[str], actions: list[str]) -> str:
    """``text`` (one ``(define ...)``) with ``predicates`` added to its ``(:predicates`` and ``actions`` appended."""
    key = "(:predicates"
    at = text.find(key)
    if at < 0 or not predicates:
        insert_at = None
    else:
        depth, i = 0, at
        while True:
            depth += {"(": 1, ")": -1}.get(text[i], 0)
            if depth == 0:
                break
            i += 1
        insert_at = i
    if insert_at is not None:
        text = text[:insert_at] + "\n    " + "\n    ".join(p.strip() for p in predicates) + text[insert_at:]
    end = text.rstrip().rfind(")")
    return text[:end] + "\n\n  " + "\n\n  ".join(actions) + ")\n"


def _update_scene(ctx: _Context, plan, goal: StepGoal | None) -> None:
    """Algorithm 1's scene update: poses, the arm, and the contents that pours moved."""
    scene, value = ctx.scene, ctx.planner.value
    moved = False
    for atom in ctx.state:
        if atom.predicate == "atpose":
            vid, pose = ctx.names.ident(atom.args[0]), value(atom.args[1])
            if not np.allclose(scene.poses[vid], pose.T):
                scene.poses[vid] = pose.T
                moved = True
        elif atom.predicate == "atconf":
            scene.q = value(atom.args[0]).q
    for name, args in plan:
        if name == "pour" and goal is not None and goal.action == "pour":
            dst = ctx.names.ident(args[4])
            substance = goal.params["reagent"]
            kind = scene.liquids if "target_ml" in goal.params else scene.solids
            amount = goal.params.get("target_ml", goal.params.get("target_g", 0.0))
            kind[dst][substance] = kind[dst].get(substance, 0.0) + amount
    if moved:
        ctx.samplers.scene_updated()
