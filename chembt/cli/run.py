"""``chembt run [EXP.xdl|plan.json|TREE.xml] [--lab] [--robot] [--backend sim|real] [--seed N] [--record DIR] [--live] [--gui]``.

Plans the experiment (or reads a saved plan), compiles it into a behaviour tree and runs
it: on the simulated lab by default, on the bench with ``--backend real``. With no
arguments it runs trees/solubility_nacl.xdl on the simulated paper_lab. The run record
goes to ``--record DIR`` (default: a timestamped folder under runs/).

An experiment's tree starts with the look-around (the ``look_around`` skill: every tagged
vessel found by the camera) and a ``plan`` node that plans the experiment on the bench as
the camera saw it and adds the compiled steps after itself, so the look and the planning
are status changes in the live view and the record like every step. A behaviour tree
written in BehaviorTree.CPP XML (``chembt tree --format btcpp-xml``, Groot, trees/*.xml)
runs as it is written (:mod:`chembt.bt.btcpp`).

Exit codes: 0 done, 2 bad input, 3 no plan, 4 aborted safely (heaters and stirrers off,
the arm stopped, the record kept).
"""

from __future__ import annotations

import copy
import json
import signal
import sys
from pathlib import Path

import py_trees
from py_trees.common import Status

from chembt.bt.belief import current as current_belief
from chembt.bt.btcpp import is_btcpp, load_tree
from chembt.bt.clock import clock_for
from chembt.bt.compiler import compile_plan
from chembt.bt.executive import Executive
from chembt.bt.record import RunRecord, check_record_dir, default_record_dir
from chembt.bt.registry import discover
from chembt.bt.skill import SkillContext
from chembt.capabilities import skill_view
from chembt.collision import CollisionWorld
from chembt.errors import AbortedError, ChembtError, Diagnostic, InputError, Location
from chembt.motion.planner import MotionPlanner
from chembt.perception import refine_hook
from chembt.plan import Plan
from chembt.resources import DEFAULT_EXPERIMENT, DEFAULT_LAB, tree_file
from chembt.robots import load_robot
from chembt.sim import SimBackend
from chembt.tamp import plan_experiment
from chembt.tamp.reachability import check_bench
from chembt.view.run import run_views, write_report_of
from chembt.world.binding import bind
from chembt.world.capability import require_executable
from chembt.world.layout import load_lab
from chembt.xdl import parse_file


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "run",
        help="plan and run an experiment (simulated lab by default)",
        description="Plan an XDL experiment (or read a plan JSON from chembt plan --out), compile it into a behaviour "
        "tree and run it. Exit 0 done, 2 bad input, 3 no plan, 4 aborted safely.",
    )
    add_input_arguments(parser)
    parser.add_argument(
        "--backend", choices=("sim", "real"), default="sim", help="the simulated lab (default) or the real bench"
    )
    parser.add_argument("--record", metavar="DIR", help="where the run record goes (default: runs/<timestamp>/)")
    parser.add_argument("--live", action="store_true", help="show the tree with statuses and progress bars as it runs")
    parser.add_argument("--gui", action="store_true", help="open the pybullet window (simulation only)")
    parser.add_argument("--view", action="store_true", help="serve a live 3-D view of the run on localhost (viser)")
    parser.add_argument("--port", type=int, default=8080, metavar="N", help="the --view server's port (default 8080)")
    parser.add_argument(
        "--max-sim-time",
        type=float,
        metavar="S",
        default=6 * 3600.0,
        help="abort a run that takes longer than this on its clock (default 6 h)",
    )
    parser.add_argument(
        "--attempts", type=int, metavar="N", help="attempts of each motion before giving up (default 3)"
    )
    parser.add_argument("--robot-ip", metavar="IP", help="the Panda's address (real backend)")
    parser.add_argument("--camera", metavar="SOURCE", default="0", help="OpenCV camera index or URL (real backend)")
    parser.add_argument(
        "--dry-run", action="store_true", help="real backend: check devices, camera and the plan, move nothing"
    )
    parser.add_argument(
        "--no-perception",
        action="store_true",
        help="plan on the layout's nominal poses and grasp without looking again (no AprilTag look-around)",
    )
    parser.add_argument(
        "--no-refine",
        action="store_true",
        help="look around before planning, but grasp without looking again (RefineBeforeGrasp off)",
    )
    parser.set_defaults(func=run)


def add_input_arguments(parser) -> None:
    """The experiment, lab, robot and seed: shared by ``chembt run`` and ``chembt tree``."""
    parser.add_argument(
        "experiment",
        nargs="?",
        metavar="EXP.xdl",
        help="an XDL experiment, a plan JSON, or (chembt run) a BT.CPP tree XML (default: trees/solubility_nacl.xdl)",
    )
    parser.add_argument("--lab", metavar="LAB.yaml", help="the lab layout (default: trees/labs/paper_lab.yaml)")
    parser.add_argument("--robot", choices=("panda7", "panda8"), help="the robot (default: the lab's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the planner and the simulated lab (default 0)")


def resolve_lab_path(name: str | None, plan_lab: str | None = None) -> Path:
    """A lab given as a path, or by name (``paper_lab``) under trees/labs/."""
    for candidate in (name, plan_lab):
        if not candidate:
            continue
        path = Path(candidate)
        if path.is_file():
            return path
        named = tree_file(f"labs/{Path(candidate).stem}.yaml")
        if named.is_file():
            return named
        if candidate == name:
            return path  # let load_lab report the missing file
    return tree_file(DEFAULT_LAB)


def load_inputs(args, plan_now: bool = True):
    """(plan, lab, source path) from the command line: plan the XDL, or read a plan JSON.

    With ``plan_now`` False an XDL experiment comes back unplanned (an Experiment in place
    of the plan), for ``chembt run`` to plan after the look-around. Raises InputError (bad
    experiment, lab or plan file) and NoPlanError (nothing found).
    """
    source = Path(args.experiment) if args.experiment else tree_file(DEFAULT_EXPERIMENT)
    if source.suffix.lower() == ".json":
        try:
            data = json.loads(source.read_text(encoding="utf-8"))
            plan = Plan.from_json(data)
        except FileNotFoundError:
            raise InputError(Diagnostic(Location(str(source)), "no such plan file")) from None
        except json.JSONDecodeError as exc:
            raise InputError(Diagnostic(Location(str(source), exc.lineno, exc.colno), f"not JSON: {exc.msg}")) from None
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(
                Diagnostic(Location(str(source)), f"not a chembt plan: {type(exc).__name__}: {exc}")
            ) from None
        lab = load_lab(resolve_lab_path(args.lab, plan.lab))
        return plan, lab, str(source)

    experiment = parse_file(source)
    lab = load_lab(resolve_lab_path(args.lab))
    require_executable(experiment, lab)  # every step the bench cannot execute, at once (exit 2)
    bind(experiment, lab)
    if not plan_now:
        return experiment, lab, str(source)
    return plan_for(experiment, lab, args.robot or lab.robot.model, args.seed, source), lab, str(source)


def plan_for(experiment, lab, robot_name: str, seed: int, source):
    """The task and motion plan of ``experiment`` in ``lab`` (NoPlanError when there is none)."""
    return plan_experiment(experiment, lab, robot_name, seed=seed)


def make_backend(args, lab, robot_name: str):
    """The backend the options ask for (the real one needs the optional franky extra: imported only then)."""
    if args.backend == "real":
        from chembt.backends.real import RealBackend

        camera = int(args.camera) if str(args.camera).isdigit() else args.camera
        backend = RealBackend(lab, robot_ip=args.robot_ip, camera_source=camera)
        backend.preflight(require_arm=True)
        return backend
    return SimBackend(lab, robot=robot_name, seed=args.seed, gui=args.gui)


def make_planner(robot, lab, seed: int | None):
    """The motion planner used to replan, to move the camera and to plan hand-written trees' motions at run time.

    Seeded by the run's seed, so that two runs of one seed move alike (each OMPL query is
    seeded from it: chembt.motion.planner); None is the planner's own fixed default.
    """
    return MotionPlanner(robot, CollisionWorld(robot, lab), rng=seed)


def make_perception(backend, lab, robot, planner):
    """The perception hook for RefineBeforeGrasp and the look-around (``chembt.perception.refine_hook``)."""
    return refine_hook(backend=backend, lab=lab, robot=robot, planner=planner)


def run(args) -> int:
    if args.gui and args.backend != "sim":
        raise InputError("--gui: only the simulated lab has a window (use --backend sim)")
    if args.attempts is not None and args.attempts < 1:
        raise InputError(f"--attempts: at least 1 attempt, got {args.attempts}")
    if not args.max_sim_time > 0:
        raise InputError(f"--max-sim-time: a positive number of seconds, got {args.max_sim_time}")
    if args.record:
        check_record_dir(args.record)  # before minutes of work, not after
    if args.experiment and is_btcpp(args.experiment):
        return run_tree_file(args)
    loaded, lab, source = load_inputs(args, plan_now=False)
    plan = loaded if isinstance(loaded, Plan) else None
    robot_name = args.robot or (plan.robot if plan else None) or lab.robot.model
    if plan is None:
        check_bench(loaded, lab, robot_name)  # a bench the arm cannot serve: exit 3 before the lab starts
    if args.backend == "real" and args.dry_run:
        from chembt.backends.real import dry_run  # the real bench's extra

        plan = plan or plan_for(loaded, lab, robot_name, args.seed, source)
        for check in dry_run(lab, plan, camera_source=int(args.camera) if str(args.camera).isdigit() else args.camera):
            print(check)
        return 0
    planning: list[PlanSteps] = []

    def build(context, registry, perception):
        if plan is not None:  # a saved plan: its poses are what it was planned on
            root = compile_plan(plan, context, registry, source=source)
            context.record.event("plan", **plan_fields(plan, lab, robot_name, args, context.backend, perception))
            return root
        steps = PlanSteps(loaded, lab, robot_name, args, source, context, registry, perception)
        planning.append(steps)
        children = [] if perception is None else [registry.get("look_around").cls("look around", {}, context)]
        return py_trees.composites.Sequence(name=str(loaded.path), memory=True, children=[*children, steps])

    outcome = execute(
        args,
        lab,
        robot_name,
        build,
        experiment=plan.experiment if plan else str(loaded.path),
        plan_seed=args.seed,
    )
    if planning and planning[0].error is not None:
        raise planning[0].error  # no plan (exit 3) or a plan that does not compile (exit 2); the record is kept
    return report(outcome)


def run_tree_file(args) -> int:
    """``chembt run TREE.xml``: a BT.CPP tree run as it is written (checked in full before anything starts)."""
    lab = load_lab(resolve_lab_path(args.lab))
    robot_name = args.robot or lab.robot.model
    registry = discover()
    shown = load_tree(
        args.experiment, SkillContext(lab=lab), registry
    )  # every problem at file:line, exit 2, nothing started

    def build(context, registry, perception):
        return load_tree(args.experiment, context, registry).root

    return report(execute(args, lab, robot_name, build, experiment=shown.tree_id, plan_seed=args.seed))


def execute(args, lab, robot_name: str, build, experiment: str, plan_seed: int | None):
    """Start the backend and the record, build the tree with ``build(context, registry, perception)``, run it.

    Whatever fails before the tree runs (planning, compiling, Ctrl-C) still leaves the lab
    safe and the record closed. The lab's own substances are known for the run's duration only.
    """
    with lab.substances.installed():
        return _execute(args, lab, robot_name, build, experiment, plan_seed)


def _execute(args, lab, robot_name: str, build, experiment: str, plan_seed: int | None):
    robot = load_robot(robot_name)
    backend = make_backend(args, lab, robot_name)
    handed = skill_view(backend)  # what skills, perception and the record get: device interfaces, no simulator
    record = RunRecord(Path(args.record) if args.record else default_record_dir(), clock=handed.clock)
    backend.set_event_sink(record.device_sink)
    _sigterm_as_interrupt()
    try:
        planner = make_planner(robot, lab, plan_seed)
        perception = None if args.no_perception else make_perception(handed, lab, robot, planner)
        options = {"attempts": args.attempts} if args.attempts else {}
        context = SkillContext(
            backend=handed,
            robot=robot,
            planner=planner,
            lab=lab,
            record=record,
            options=options,
            perception=None if args.no_refine else perception,
        )
        registry = discover()
        for problem in registry.problems:  # a broken plugin is named; the others still load
            print(f"warning: {problem}", file=sys.stderr)
            record.event("plugin_problem", message=problem)
        root = build(context, registry, perception)
        view = run_views(args, root, record, backend, robot, lab, robot_name)
        outcome = Executive(
            root,
            context,
            clock_for(handed),
            record,
            experiment=experiment,
            view=view,
            max_sim_time_s=args.max_sim_time,
        ).run()
        truth = getattr(backend, "truth", None)  # the simulator's: for evaluation, never seen by the run
        if truth is not None:
            record.add_to_summary("simulation", truth.simulation_block(outcome.results))
    except BaseException:
        warn_still_on(
            backend.safe_stop()
        )  # planning or compiling failed, or Ctrl-C before the tree ran: still leave it safe
        record.close()
        raise
    finally:
        backend.close()
    return outcome


def report(outcome) -> int:
    """The record's folder and the result line; an aborted run raises AbortedError (exit 4)."""
    warn_still_on(outcome.stop_failures)
    write_report_of(outcome.record_dir)
    print(f"record: {outcome.record_dir}")
    line = result_line(outcome.results)
    if line:
        print(f"result: {line}")
    truth = truth_line(outcome.record_dir, outcome.results)
    if truth:
        print(f"simulation: {truth}")
    if outcome.outcome != "done":
        how = (
            "safely (heaters and stirrers off, arm stopped)"
            if not outcome.stop_failures
            else "but some stop commands failed (see the warnings: those parts may still be on)"
        )
        raise AbortedError(f"run aborted {how}: {outcome.reason}; record kept in {outcome.record_dir}")
    return 0


def warn_still_on(failures) -> None:
    """Name on stderr every part whose stop command failed (chembt.capabilities.StopFailure): it may still be on."""
    for failure in failures or []:
        print(f"warning: {failure}", file=sys.stderr)


def plan_fields(plan, lab, robot_name: str, args, backend, perception) -> dict:
    """The run record's ``plan`` event."""
    return dict(
        experiment=plan.experiment,
        lab=lab.name,
        robot=robot_name,
        seed=args.seed,
        backend=args.backend,
        goals=len(plan.goals),
        actions=len(plan.actions()),
        stats=plan.stats,
        parameters=getattr(backend, "parameters", None),
        perception=perception is not None,
    )


class PlanSteps(py_trees.behaviour.Behaviour):
    """Plan the experiment on the bench as the look-around saw it, then run its steps (added after this node).

    The planning happens within one tick, so the run clock stands still while it plans
    (nothing moves meanwhile: the look-around has returned). No plan (NoPlanError) or a
    plan that does not compile (InputError) fails this node; the command line raises it
    after the safe halt (exit 3 or 2).
    """

    def __init__(
        self, experiment, lab, robot_name: str, args, source: str, context: SkillContext, registry, perception
    ):
        super().__init__(name="plan")
        self.experiment, self.lab, self.robot_name, self.args, self.source = experiment, lab, robot_name, args, source
        self.context, self.registry, self.perception = context, registry, perception
        self.error: ChembtError | None = None
        self.plan: Plan | None = None

    def update(self) -> Status:
        if self.plan is not None:
            return Status.SUCCESS
        self.feedback_message = "planning"
        try:
            plan = plan_for(self.experiment, lab_as_believed(self.lab), self.robot_name, self.args.seed, self.source)
            steps = compile_plan(plan, self.context, self.registry, source=self.source)
        except ChembtError as exc:
            self.error = exc
            self.feedback_message = str(exc).splitlines()[0]
            return Status.FAILURE
        self.plan = plan
        parent = self.parent
        assert isinstance(parent, py_trees.composites.Composite)  # the run's root Sequence
        for goal in list(steps.children):
            steps.remove_child(goal)
            for node in goal.iterate():
                node.setup()
            parent.add_child(goal)
        self.context.record.event(
            "plan", **plan_fields(plan, self.lab, self.robot_name, self.args, self.context.backend, self.perception)
        )
        self.feedback_message = f"{len(plan.goals)} steps, {len(plan.actions())} actions"
        return Status.SUCCESS


def lab_as_believed(lab):
    """A copy of ``lab`` whose vessels stand where the scene belief says the camera saw them."""
    belief = current_belief()
    if belief is None:
        return lab
    seen = copy.copy(lab)
    seen.vessels = {vid: copy.copy(v) for vid, v in lab.vessels.items()}
    for vid in seen.vessels:
        if belief.source(vid) == "perception":
            seen.vessels[vid].pose = belief.pose(vid)
    return seen


def truth_line(record_dir, results: dict) -> str | None:
    """The simulated sample's true solubility beside the measurement: written after the run, for evaluation."""
    solubility = results.get("solubility")
    try:
        summary = json.loads((Path(record_dir) / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    truth = (summary.get("simulation") or {}).get("truth") or {}
    if not solubility or truth.get("solubility_g_per_100g") is None:
        return None
    true_value = float(truth["solubility_g_per_100g"])
    error = 100.0 * abs(float(solubility["solubility_g_per_100g"]) - true_value) / true_value
    line = f"the simulated sample's truth {true_value:.2f} g per 100 g water (measured {error:.1f} % off)"
    if truth.get("handbook_g_per_100g") is not None:
        line += f"; the handbook's {float(truth['handbook_g_per_100g']):.2f}"
    return line


def result_line(results: dict) -> str | None:
    """The run's result in one line: the solubility measured, or the recrystallisation's outcome."""
    solubility = results.get("solubility")
    if solubility:
        line = f"{solubility['solubility_g_per_100g']:.2f} g {solubility['solute']} per 100 g water"
        if solubility.get("temperature_c") is not None:
            line += f" at {solubility['temperature_c']:.1f} °C"
        if solubility.get("solute_source"):
            line += f"; solute {solubility['solute_g']:.2f} g from the {solubility['solute_source']}"
        if solubility.get("water_source") and not solubility["water_source"].startswith("balance"):
            line += f"; water {solubility['water_g']:.2f} g from {solubility['water_source']}"
        return line
    recrystallisation = results.get("recrystallisation")
    if recrystallisation:

        def at(key):
            return "" if recrystallisation.get(key) is None else f" at {recrystallisation[key]:.1f} °C"

        hot = "dissolved hot" + at("dissolved_at_c") if recrystallisation.get("dissolved_hot") else "not dissolved hot"
        cold = (
            "crystals observed" + at("crystals_at_c")
            if recrystallisation.get("crystals_observed")
            else "no crystals observed"
        )
        rise = recrystallisation.get("turbidity_rise_pct")
        return f"recrystallisation: {hot}, {cold}" + ("" if rise is None else f" (turbidity +{rise:.0f} %)")
    return None


def _sigterm_as_interrupt() -> None:
    """SIGTERM halts like Ctrl-C: safely, with the record kept."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        pass
