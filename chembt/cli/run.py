"""``chembt run [EXP.xdl|plan.json] [--lab] [--robot] [--backend sim|real] [--seed N] [--record DIR] [--live] [--gui]``.

Plans the experiment (or reads a saved plan), compiles it into a behaviour tree and runs
it: on the simulated lab by default, on the bench with ``--backend real``. With no
arguments it runs trees/solubility_nacl.xdl on the simulated paper_lab. The run record
goes to ``--record DIR`` (default: a timestamped folder under runs/).

Exit codes: 0 done, 2 bad input, 3 no plan, 4 aborted safely (heaters and stirrers off,
the arm stopped, the record kept).
"""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "run",
        help="plan and run an experiment (simulated lab by default)",
        description="Plan an XDL experiment (or read a plan JSON from chembt plan --out), compile it into a behaviour "
        "tree and run it. Exit 0 done, 2 bad input, 3 no plan, 4 aborted safely.",
    )
    add_input_arguments(parser)
    parser.add_argument("--backend", choices=("sim", "real"), default="sim", help="the simulated lab (default) or the real bench")
    parser.add_argument("--record", metavar="DIR", help="where the run record goes (default: runs/<timestamp>/)")
    parser.add_argument("--live", action="store_true", help="show the tree with statuses and progress bars as it runs")
    parser.add_argument("--gui", action="store_true", help="open the pybullet window (simulation only)")
    parser.add_argument("--max-sim-time", type=float, metavar="S", default=6 * 3600.0,
                        help="abort a run that takes longer than this on its clock (default 6 h)")
    parser.add_argument("--attempts", type=int, metavar="N", help="attempts of each motion before giving up (default 3)")
    parser.add_argument("--robot-ip", metavar="IP", help="the Panda's address (real backend)")
    parser.add_argument("--camera", metavar="SOURCE", default="0", help="OpenCV camera index or URL (real backend)")
    parser.add_argument("--dry-run", action="store_true", help="real backend: check devices, camera and the plan, move nothing")
    parser.add_argument("--no-perception", action="store_true",
                        help="plan on the layout's nominal poses and grasp without looking again (no AprilTag look-around)")
    parser.add_argument("--no-refine", action="store_true",
                        help="look around before planning, but grasp without looking again (RefineBeforeGrasp off)")
    parser.set_defaults(func=run)


def add_input_arguments(parser) -> None:
    """The experiment, lab, robot and seed: shared by ``chembt run`` and ``chembt tree``."""
    parser.add_argument("experiment", nargs="?", metavar="EXP.xdl",
                        help="an XDL experiment, or a plan JSON (default: trees/solubility_nacl.xdl)")
    parser.add_argument("--lab", metavar="LAB.yaml", help="the lab layout (default: trees/labs/paper_lab.yaml)")
    parser.add_argument("--robot", choices=("panda7", "panda8"), help="the robot (default: the lab's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the planner and the simulated lab (default 0)")


def resolve_lab_path(name: str | None, plan_lab: str | None = None) -> Path:
    """A lab given as a path, or by name (``paper_lab``) under trees/labs/."""
    from chembt.resources import DEFAULT_LAB, tree_file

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
    from chembt.errors import Diagnostic, InputError, Location, NoPlanError
    from chembt.plan import Plan
    from chembt.resources import DEFAULT_EXPERIMENT, tree_file
    from chembt.world.layout import load_lab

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
            raise InputError(Diagnostic(Location(str(source)), f"not a chembt plan: {type(exc).__name__}: {exc}")) from None
        lab = load_lab(resolve_lab_path(args.lab, plan.lab))
        return plan, lab, str(source)
    from chembt.world.binding import bind
    from chembt.xdl import parse_file

    from chembt.world.capability import require_executable

    experiment = parse_file(source)
    lab = load_lab(resolve_lab_path(args.lab))
    require_executable(experiment, lab)  # every step the bench cannot execute, at once (exit 2)
    bind(experiment, lab)
    if not plan_now:
        return experiment, lab, str(source)
    return plan_for(experiment, lab, args.robot or lab.robot.model, args.seed, source), lab, str(source)


def plan_for(experiment, lab, robot_name: str, seed: int, source):
    """The task and motion plan of ``experiment`` in ``lab`` (NoPlanError when there is none)."""
    from chembt.errors import NoPlanError

    try:
        from chembt.tamp import plan_experiment
    except ImportError as exc:
        raise NoPlanError(f"{source}: the task planner is not available in this installation ({exc})") from None
    return plan_experiment(experiment, lab, robot_name, seed=seed)


def make_backend(args, lab, robot_name: str):
    """The backend the options ask for (heavy imports here, not at the top)."""
    if args.backend == "real":
        from chembt.backends.real import RealBackend

        camera = int(args.camera) if str(args.camera).isdigit() else args.camera
        backend = RealBackend(lab, robot_ip=args.robot_ip, camera_source=camera)
        backend.preflight(require_arm=True)
        return backend
    from chembt.backends.sim import SimBackend

    return SimBackend(lab, robot=robot_name, seed=args.seed, gui=args.gui)


def make_planner(robot, lab, seed: int | None):
    """The motion planner used to replan at run time, or None when it cannot be built.

    ``seed`` None leaves OMPL's process-wide random generator to whoever seeds it first (the
    task planner, when it plans in this process: seeding twice makes OMPL complain).
    """
    try:
        from chembt.collision import CollisionWorld
        from chembt.motion.planner import MotionPlanner
    except ImportError:
        return None
    return MotionPlanner(robot, CollisionWorld(robot, lab), rng=seed)


def make_perception(backend, lab, robot, planner):
    """The perception hook for RefineBeforeGrasp (``chembt.perception.refine_hook``), if built."""
    try:
        from chembt.perception import refine_hook
    except ImportError:
        return None
    return refine_hook(backend=backend, lab=lab, robot=robot, planner=planner)


def run(args) -> int:
    from chembt.bt.clock import clock_for
    from chembt.bt.compiler import compile_plan
    from chembt.bt.executive import Executive
    from chembt.bt.live import make_view
    from chembt.bt.record import RunRecord, check_record_dir, default_record_dir
    from chembt.bt.registry import discover
    from chembt.bt.skill import SkillContext
    from chembt.errors import AbortedError, InputError
    from chembt.plan import Plan
    from chembt.robots import load_robot

    if args.gui and args.backend != "sim":
        raise InputError("--gui: only the simulated lab has a window (use --backend sim)")
    if args.attempts is not None and args.attempts < 1:
        raise InputError(f"--attempts: at least 1 attempt, got {args.attempts}")
    if not args.max_sim_time > 0:
        raise InputError(f"--max-sim-time: a positive number of seconds, got {args.max_sim_time}")
    if args.record:
        check_record_dir(args.record)  # before minutes of work, not after
    loaded, lab, source = load_inputs(args, plan_now=False)
    plan = loaded if isinstance(loaded, Plan) else None
    robot_name = args.robot or (plan.robot if plan else None) or lab.robot.model
    robot = load_robot(robot_name)
    if args.backend == "real" and args.dry_run:
        from chembt.backends.real import dry_run

        plan = plan or plan_for(loaded, lab, robot_name, args.seed, source)
        for check in dry_run(lab, plan, camera_source=int(args.camera) if str(args.camera).isdigit() else args.camera):
            print(check)
        return 0
    backend = make_backend(args, lab, robot_name)
    record = RunRecord(Path(args.record) if args.record else default_record_dir(), clock=backend.clock)
    backend.set_event_sink(record.device_sink)
    _sigterm_as_interrupt()
    try:
        planner = make_planner(robot, lab, args.seed if plan is not None else None)
        perception = None if args.no_perception else make_perception(backend, lab, robot, planner)
        if plan is None:
            planning_lab = look_around(backend, lab, planner, perception, record) if perception else lab
            plan = plan_for(loaded, planning_lab, robot_name, args.seed, source)
        options = {"attempts": args.attempts} if args.attempts else {}
        context = SkillContext(backend=backend, robot=robot, planner=planner, lab=lab, record=record, options=options,
                               perception=None if args.no_refine else perception)
        registry = discover()
        for problem in registry.problems:  # a broken plugin is named; the others still load
            print(f"warning: {problem}", file=sys.stderr)
            record.event("plugin_problem", message=problem)
        root = compile_plan(plan, context, registry, source=source)
        view = make_view(root, live=args.live, stream=sys.stdout)
        record.event("plan", experiment=plan.experiment, lab=lab.name, robot=robot_name, seed=args.seed,
                     backend=args.backend, goals=len(plan.goals), actions=len(plan.actions()), stats=plan.stats,
                     parameters=getattr(backend, "parameters", None), perception=perception is not None)
        outcome = Executive(root, context, clock_for(backend), record, experiment=plan.experiment, view=view,
                            max_sim_time_s=args.max_sim_time).run()
    except BaseException:
        backend.safe_stop()  # planning or compiling failed, or Ctrl-C before the tree ran: still leave it safe
        record.close()
        raise
    finally:
        backend.close()
    print(f"record: {outcome.record_dir}")
    line = result_line(outcome.results)
    if line:
        print(f"result: {line}")
    if outcome.outcome != "done":
        raise AbortedError(f"run aborted safely (heaters and stirrers off, arm stopped): {outcome.reason}; record kept in {outcome.record_dir}")
    return 0


def result_line(results: dict) -> str | None:
    """The run's result in one line: the solubility against the handbook, or the recrystallisation's outcome."""
    solubility = results.get("solubility")
    if solubility:
        line = f"{solubility['solubility_g_per_100g']:.2f} g {solubility['solute']} per 100 g water"
        if solubility.get("temperature_c") is not None:
            line += f" at {solubility['temperature_c']:.1f} °C"
        if solubility.get("literature_g_per_100g") is not None:
            line += f" (literature {solubility['literature_g_per_100g']:.2f}, error {solubility['error_pct']:.1f} %)"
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
        cold = "crystals observed" + at("crystals_at_c") if recrystallisation.get("crystals_observed") else "no crystals observed"
        rise = recrystallisation.get("turbidity_rise_pct")
        return f"recrystallisation: {hot}, {cold}" + ("" if rise is None else f" (turbidity +{rise:.0f} %)")
    return None


def look_around(backend, lab, planner, hook, record):
    """The look-around before planning: every tagged vessel's pose from the camera, then back to the start.

    Returns the lab with the perceived poses (unseen vessels keep their nominal poses and
    are reported; RefineBeforeGrasp looks again before each grasp).
    """
    from chembt.perception import perceived_lab
    from chembt.bt.following import Follower, set_vessel_pose

    perception = getattr(hook, "perception", None)
    if perception is None:
        return lab
    q_start = backend.arm.joint_state().positions.copy()
    wanted = [vid for vid, v in lab.vessels.items() if v.tag_id is not None]
    report = perception.look_around(wanted)
    record.event("look_around", seen={vid: e.pose[:3, 3].round(4).tolist() for vid, e in report.estimates.items()},
                 missing=report.missing, images=report.images, unreachable_views=report.unreachable_views,
                 sim_time_s=report.sim_time_s)
    if report.missing:
        print(f"look-around: not seen {', '.join(report.missing)} (planning with their layout poses)", file=sys.stderr)
    back = planner.plan_to_config(backend.arm.joint_state().positions, q_start, constrained=False)
    if back.ok:
        follower = Follower(backend.arm, backend.clock, back.trajectory)
        follower.start()
        while not follower.poll():
            backend.step(backend.control_period)
    for vid, estimate in report.estimates.items():  # replans and looks see the bench as the camera did
        set_vessel_pose(planner, lab, vid, estimate.pose)
    return perceived_lab(lab, report.estimates)


def _sigterm_as_interrupt() -> None:
    """SIGTERM halts like Ctrl-C: safely, with the record kept."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        pass
