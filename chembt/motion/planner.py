"""Constrained and free motion planning for the arm with OMPL.

A query goes: check the start and the goal candidates (limits, collisions, tilt) -> plan
with OMPL (on a ProjectedStateSpace when the vessel must stay upright) -> shortcut and
smooth with OMPL's PathSimplifier (on the constrained space its interpolation is geodesic,
so shortcuts stay on the constraint) -> interpolate densely -> check the path at a fine
resolution -> time it with Ruckig along its arc length -> check the timed trajectory at the
control rate. Every failure is an answer (:class:`MotionResult` with a :class:`Reason`),
never an exception, because the task planner chooses what to try next from the reason.

Budgets are nominal seconds of effort (chembt.effort): every checked state and every
constraint evaluation is charged, and a query stops when its budget is spent or, as an error
path only, at the wall-clock safety stop (Reason.SAFETY_STOP). A query's sampling is a
function of the planner's seed and the queries before it on that planner: OMPL draws the
seeds of the random generators a query creates (its RRTConnect's sampler, its simplifier)
from one process-wide generator, which each query reseeds from the planner's numpy rng
(see ``_OmplSeeds``). So the same seed gives the same path on any load, and twice in one
process. PRM* ("prmstar", ``warm_up``) is the exception: its solution check runs on a thread
of its own that polls the growing roadmap, so how far the roadmap grows varies.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from chembt import effort
from chembt.motion.checks import check_path, check_trajectory, max_tilt
from chembt.motion.constraint import VESSEL_AXIS_IN_TCP, VESSEL_FRAME, UprightAxis, UprightConstraint
from chembt.motion.timing import TimingError, time_path
from chembt.motion.trajectory import Trajectory
from chembt.robots.grasp import R_TCP_GRASPED

BAND_FRACTION = 0.5
"""OMPL's constraint tolerance as a fraction of the user's tilt tolerance: planned states
stay within half of it, which leaves the other half for the spline through them and the
short joint-space links to the exact start and goal (all re-checked afterwards)."""

PROJECTION_DELTA = 0.05
"""Step (rad) of the projected space's geodesic interpolation: each step is projected back
onto the constraint and checked, so this is the constrained planner's check resolution."""

LINE_JUMP = 2.0
"""A projected straight line is refused where consecutive projected states lie further
apart than this many line steps (the projection jumped to another part of the manifold)."""

RAISES_M = (0.0, 0.04, 0.12, 0.20)
"""How far above the higher of its two ends a raised carry (lift, across, lower) takes the
held vessel, tried in turn: first at that end's height (the 7-DoF arm's turned-over wrist
reaches its joint 5 limit a few centimetres above a pour over the hotplate)."""

PINNED_RAD = 0.01
"""A raised end this close to a joint limit was pinned there by the IK's clipping: the
spline through it would overshoot the limit."""

FREE_RESOLUTION = 0.005
"""Unconstrained motion check resolution, as a fraction of the joint space's extent
(about 0.05 rad for the Panda)."""


LIMIT_MARGIN_RAD = 0.05
"""IK candidates closer than this to a joint limit go last: a configuration pinned at its
limits (manipulability ascent clips there) has little room to move upright, and the goal of
one move is the start of the next."""


def clear_of_limits_first(robot, candidates) -> list[np.ndarray]:
    """The candidates, those at least LIMIT_MARGIN_RAD from every joint limit first
    (otherwise in their given order, e.g. best manipulability first)."""
    return sorted(candidates, key=lambda q: robot.limit_margin(q) < LIMIT_MARGIN_RAD)


ROADMAP_REUSE_LIMIT = 100
"""Milestones beyond which "auto" stops reusing a scene's PRM* roadmap (see
MotionPlanner._choose_planner for the measurement behind it)."""

SIMPLIFY_MIN_S, SIMPLIFY_FRACTION = 0.3, 1.0
"""Path simplification may take this much effort (nominal seconds): at least SIMPLIFY_MIN_S,
or this share of the planning budget."""

DEFAULT_PLANNER_SEED = 0
"""The random stream of a planner made without an rng: the same on every run (as robot.ik's)."""

OMPL_PROCESS_SEED = 20201
"""OMPL's process-wide seed, set once when this module is imported, before any OMPL object
exists (so OMPL never says that random number generation already started)."""


class Reason(str, enum.Enum):
    """Why a motion query failed (or OK). The task planner branches on these."""

    OK = "ok"
    INVALID_INPUT = "invalid_input"
    START_OUT_OF_LIMITS = "start_out_of_limits"
    START_IN_COLLISION = "start_in_collision"
    START_VIOLATES_CONSTRAINT = "start_violates_constraint"
    NO_IK = "no_ik"
    GOAL_OUT_OF_LIMITS = "goal_out_of_limits"
    GOAL_IN_COLLISION = "goal_in_collision"
    GOAL_VIOLATES_CONSTRAINT = "goal_violates_constraint"
    NO_PATH = "no_path"
    PATH_INVALID = "path_invalid"
    TIMING_INFEASIBLE = "timing_infeasible"
    TRAJECTORY_INVALID = "trajectory_invalid"
    SAFETY_STOP = "safety_stop"  # the wall-clock safety stop ended the search (chembt.effort)


@dataclass
class MotionResult:
    """The answer to a motion query; ``path`` is (N, n) joint states, ``trajectory`` timed."""

    ok: bool
    reason: Reason
    message: str
    path: np.ndarray | None = None
    trajectory: Trajectory | None = None
    stats: dict = field(default_factory=dict)

    @classmethod
    def failure(cls, reason: Reason, message: str, **stats) -> MotionResult:
        return cls(False, reason, message, None, None, dict(stats))


class _Space:
    """One OMPL space (free, or upright with a given tolerance) with its roadmap."""

    def __init__(self, planner: MotionPlanner, constrained: bool, tolerance: float):
        robot = planner.robot
        self.n = len(robot.joint_names)
        self.constrained = constrained
        self.tolerance = tolerance
        self.lower = np.asarray(robot.lower, dtype=float)
        self.upper = np.asarray(robot.upper, dtype=float)
        self.ambient = ob.RealVectorStateSpace(self.n)
        bounds = ob.RealVectorBounds(self.n)
        for i in range(self.n):
            bounds.setLow(i, float(self.lower[i]))
            bounds.setHigh(i, float(self.upper[i]))
        self.ambient.setBounds(bounds)
        self.world = planner.world
        self.upright = UprightAxis(robot, planner.frame, planner.vessel_axis)
        self.valid_while: effort.Budget | None = None  # once this budget is spent every state is invalid (see _solve)
        if constrained:
            self.band = BAND_FRACTION * tolerance
            self.constraint = UprightConstraint(self.upright, self.n, self.band)
            self.space = ob.ProjectedStateSpace(self.ambient, self.constraint)
            self.space.setDelta(PROJECTION_DELTA)
            self.si = ob.ConstrainedSpaceInformation(self.space)
        else:
            self.band = None
            self.constraint = None
            self.space = self.ambient
            self.si = ob.SpaceInformation(self.space)
            self.si.setStateValidityCheckingResolution(FREE_RESOLUTION)
        self._checker = self.is_valid_state  # keep the bound method alive while OMPL holds it
        self.si.setStateValidityChecker(self._checker)
        self.si.setup()
        self.roadmap: Any = None  # a PRM* (og.PRMstar) kept across queries in one scene
        self.roadmap_objective: Any = None  # its objective (ob.PathLengthOptimizationObjective), set with it
        self.roadmap_scene = None
        self.roadmap_queries = 0

    def to_array(self, state) -> np.ndarray:
        return np.fromiter((state[i] for i in range(self.n)), dtype=float, count=self.n)

    def to_state(self, q):
        state = self.si.allocState()
        values = [float(x) for x in q]
        if self.constrained:  # projected states are filled with copy(), plain real vectors by index
            state.copy(values)
        else:
            for i, x in enumerate(values):
                state[i] = x
        return state

    def is_valid_state(self, state) -> bool:
        """OMPL's validity checker. It MUST return a Python bool (library-notes.md)."""
        q = self.to_array(state)
        return self.is_valid(q)

    def is_valid(self, q: np.ndarray) -> bool:
        if self.valid_while is not None and self.valid_while.exhausted():
            return False
        effort.charge("check")
        if np.any(q < self.lower) or np.any(q > self.upper):
            return False
        if self.constrained and self.upright.axis_in_world(q)[2] <= 0.0:
            return False  # F = (z_x, z_y) also vanishes upside down
        return not bool(self.world.in_collision(q))


class MotionPlanner:
    """Plans arm motions in one collision world; see chembt.motion for the API.

    ``planner``: "auto" (default), "rrtconnect" or "prmstar", the default for every query.
    ``frame`` and ``vessel_axis``: the robot frame holding the carried vessel and the
    vessel's up axis in it (default: the TCP and a side grasp's axis, the TCP's x).
    ``line_first``: upright queries first try the straight joint-space line projected onto
    the constraint (see ``_projected_line``), unless a query names its planner.
    """

    def __init__(
        self,
        robot,
        collision_world,
        rng=None,
        *,
        planner: str = "auto",
        frame: str = VESSEL_FRAME,
        vessel_axis=VESSEL_AXIS_IN_TCP,
        line_first: bool = True,
    ):
        if planner not in ("auto", "rrtconnect", "prmstar"):
            raise ValueError(f"planner must be 'auto', 'rrtconnect' or 'prmstar', got {planner!r}")
        self.robot = robot
        self.world = collision_world
        # the one random stream of this planner: IK restarts and each OMPL query's seed. No rng
        # given: DEFAULT_PLANNER_SEED, never the OS's entropy (chembt run's run-time planner was
        # made so for an XDL experiment, and two runs of one seed parted at its first camera move)
        if not isinstance(rng, np.random.Generator):
            rng = np.random.default_rng(DEFAULT_PLANNER_SEED if rng is None else rng)
        self.rng = rng
        self.default_planner = planner
        self.line_first = line_first  # upright queries try the projected straight line before OMPL
        self.frame = frame
        self.vessel_axis = np.asarray(vessel_axis, dtype=float)
        self._spaces: dict[tuple, _Space] = {}
        self._scene_serial = 0
        _quiet_ompl()

    # ---- scene bookkeeping -------------------------------------------------------------
    def scene_changed(self) -> None:
        """Forget roadmaps: call after moving, adding or removing objects, or attaching or
        detaching a vessel, unless the collision world counts its own ``version``."""
        self._scene_serial += 1
        for space in self._spaces.values():
            space.roadmap = None

    def _scene_key(self):
        return (self._scene_serial, getattr(self.world, "version", None))

    def _space(self, constrained: bool, tolerance: float) -> _Space:
        key = (constrained, round(float(tolerance), 6) if constrained else None)
        if key not in self._spaces:
            self._spaces[key] = _Space(self, constrained, tolerance)
        return self._spaces[key]

    # ---- queries -----------------------------------------------------------------------
    def plan_to_config(
        self,
        q_start,
        q_goals,
        *,
        constrained: bool = False,
        tolerance: float = 0.1,
        time_budget: float = 2.0,
        carrying_liquid: bool | None = None,
        planner: str | None = None,
        simplify: bool = True,
    ) -> MotionResult:
        """A timed, checked motion from q_start to any of q_goals (one (n,) or a list).

        ``time_budget``: nominal seconds of planning effort (chembt.effort), not wall time."""
        t0 = time.perf_counter()
        budget = effort.Budget(time_budget)
        carrying_liquid = constrained if carrying_liquid is None else carrying_liquid
        n = len(self.robot.joint_names)
        try:
            q_start = np.asarray(q_start, dtype=float).reshape(n)
            goals = np.asarray(q_goals, dtype=float)
            goals = goals.reshape(-1, n)
        except ValueError:
            return MotionResult.failure(Reason.INVALID_INPUT, f"start and goals must be configurations of {n} joints")
        if len(goals) == 0:
            return MotionResult.failure(Reason.INVALID_INPUT, "no goal configuration given")
        if not (tolerance > 0):
            return MotionResult.failure(Reason.INVALID_INPUT, f"tolerance must be positive, got {tolerance}")
        space = self._space(constrained, tolerance)
        upright = space.upright

        # the start
        if not self._within_limits(q_start):
            return MotionResult.failure(
                Reason.START_OUT_OF_LIMITS, f"start {np.round(q_start, 4).tolist()} is outside the joint limits"
            )
        if constrained and upright.tilt(q_start) > tolerance:
            return MotionResult.failure(
                Reason.START_VIOLATES_CONSTRAINT,
                f"the vessel is tilted {upright.tilt(q_start):.3f} rad at the start (tolerance {tolerance} rad)",
            )
        if self.world.in_collision(q_start):
            return MotionResult.failure(Reason.START_IN_COLLISION, "the start configuration is in collision")

        # the goals: keep those that are valid
        counts = {"limits": 0, "tilt": 0, "collision": 0}
        kept = []
        for g in goals:
            if not self._within_limits(g):
                counts["limits"] += 1
            elif constrained and upright.tilt(g) > tolerance:
                counts["tilt"] += 1
            elif self.world.in_collision(g):
                counts["collision"] += 1
            else:
                kept.append(g)
        if not kept:
            worst = max(counts, key=counts.get)
            reason = {
                "limits": Reason.GOAL_OUT_OF_LIMITS,
                "tilt": Reason.GOAL_VIOLATES_CONSTRAINT,
                "collision": Reason.GOAL_IN_COLLISION,
            }[worst]
            return MotionResult.failure(
                reason,
                f"no valid goal among {len(goals)}: {counts['limits']} outside the limits, "
                f"{counts['tilt']} tilted beyond {tolerance} rad, {counts['collision']} in collision",
            )

        # OMPL works on the constraint band: project the ends onto it, link them afterwards
        start_ompl = self._onto_band(space, q_start)
        goals_ompl = [(g, self._onto_band(space, g)) for g in kept]
        goals_ompl = [(g, p) for g, p in goals_ompl if p is not None]
        if start_ompl is None or not goals_ompl:
            what = "start" if start_ompl is None else "goal"
            return MotionResult.failure(
                Reason.START_VIOLATES_CONSTRAINT if what == "start" else Reason.GOAL_VIOLATES_CONSTRAINT,
                f"the {what} could not be projected onto the upright constraint within the joint limits and free space",
            )

        which = self._choose_planner(space, planner or self.default_planner)
        info: dict = {}
        solved = None
        if constrained and self.line_first and planner is None and which != "prmstar":
            # unless the query names its planner or reuses a roadmap (whose growth is the
            # point), the nearest goal first: a straight joint-space line projected onto the constraint
            for _, goal in sorted(goals_ompl, key=lambda gp: float(np.linalg.norm(gp[1] - start_ompl))):
                solved = self._projected_line(space, start_ompl, goal, budget)
                if solved is not None:
                    which = "projected-line"
                    break
                solved = self._raised_carry(space, start_ompl, goal, budget)
                if solved is not None:
                    which = "raised-carry"
                    break
            info["line_time_s"] = time.perf_counter() - t0
        if solved is None and not budget.exhausted():
            solved = self._solve(space, which, start_ompl, [p for _, p in goals_ompl], budget, simplify, info)
        plan_time = time.perf_counter() - t0
        stats = {
            "planner": which,
            "constrained": constrained,
            "tolerance_rad": tolerance,
            "goal_candidates": len(kept),
            "plan_time_s": plan_time,
            "effort_s": budget.used(),
            **info,
        }
        if solved is None:
            if budget.safety_stopped:
                return MotionResult.failure(Reason.SAFETY_STOP, f"{which}: {budget.safety_message()}", **stats)
            return MotionResult.failure(
                Reason.NO_PATH,
                f"{which} found no {'upright ' if constrained else ''}path in {time_budget:.2f} s of effort",
                **stats,
            )
        states = solved
        # which goal was reached: link the exact original goal (and start) to the path
        reached = min(range(len(goals_ompl)), key=lambda k: float(np.linalg.norm(goals_ompl[k][1] - states[-1])))
        q_goal = goals_ompl[reached][0]
        path = np.vstack([q_start[None, :], states, q_goal[None, :]])
        stats["goal_index"] = int(next(i for i, g in enumerate(goals) if np.array_equal(g, q_goal)))
        stats["path_states"] = len(path)
        stats["path_length_rad"] = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))

        # collisions are checked once, on the timed trajectory: that is the motion the arm
        # makes (OMPL already checked its states and geodesic steps)
        violations = check_path(
            self.robot,
            self.world,
            path,
            constrained,
            tolerance,
            frame=self.frame,
            axis=self.vessel_axis,
            collisions=False,
        )
        if violations:
            return MotionResult(
                False,
                Reason.PATH_INVALID,
                "planned path failed its check: " + "; ".join(map(str, violations)),
                path,
                None,
                stats,
            )
        t1 = time.perf_counter()
        meta = {
            "constrained": constrained,
            "tolerance_rad": tolerance,
            "link": self.frame,
            "upright_axis_in_link": self.vessel_axis.tolist(),
            "carrying_liquid": carrying_liquid,
            "planner": which,
        }
        try:
            traj = time_path(self.robot, path, carrying_liquid=carrying_liquid, meta=meta)
        except TimingError as exc:
            return MotionResult(False, Reason.TIMING_INFEASIBLE, f"could not time the path: {exc}", path, None, stats)
        stats["timing_time_s"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        violations = check_trajectory(
            self.robot, self.world, traj, constrained, tolerance, frame=self.frame, axis=self.vessel_axis
        )
        stats["check_time_s"] = time.perf_counter() - t2
        stats["duration_s"] = traj.duration
        if constrained:
            stats["max_tilt_rad"] = max_tilt(self.robot, traj, self.frame, self.vessel_axis)
        if violations:
            return MotionResult(
                False,
                Reason.TRAJECTORY_INVALID,
                "timed trajectory failed its check: " + "; ".join(map(str, violations)),
                path,
                traj,
                stats,
            )
        stats["total_time_s"] = time.perf_counter() - t0
        return MotionResult(True, Reason.OK, f"{which}: {len(path)} states, {traj.duration:.2f} s", path, traj, stats)

    def plan_to_pose(
        self,
        q_start,
        target,
        *,
        frame: str = "grasped",
        constrained: bool = True,
        objective: str | None = None,
        upright: bool | None = None,
        tolerance: float = 0.1,
        n_candidates: int = 3,
        attempts: int = 4,
        time_budget: float = 2.0,
        carrying_liquid: bool | None = None,
        planner: str | None = None,
        **ik_options,
    ) -> MotionResult:
        """Plan to a pose of ``frame`` ("grasped" or "tcp"): a 4x4 target, or a position.

        The paper's algorithm 2: IK with random restarts gives several goal candidates
        (maximising manipulability for transport moves: ``objective`` defaults to
        "manipulability" when constrained, "pose" otherwise); all of them are goals of one
        query; if no path is found, new candidates are drawn, up to ``attempts`` times.
        ``upright`` (default: True for a position or a constrained move) frees the yaw and
        asks only that the frame's z axis be vertical. ``frame="grasped"`` is the TCP with a
        side grasp's tool transform (``tool=`` overrides it, e.g. with a grasp depth); other
        frames are the robot's. Extra keywords go to robot.ik. ``time_budget``: nominal seconds
        of effort (chembt.effort) for the IK and the queries together.
        """
        t0 = time.perf_counter()
        budget = effort.Budget(time_budget)
        if frame == "grasped":
            frame = "tcp"
            ik_options.setdefault("tool", _side_grasp_tool())
        objective = objective or ("manipulability" if constrained else "pose")
        target = np.asarray(target, dtype=float)
        if target.shape == (3,):
            T = np.eye(4)
            T[:3, 3] = target
            upright = True if upright is None else upright
        elif target.shape == (4, 4):
            T = target
            upright = constrained if upright is None else upright
        else:
            return MotionResult.failure(
                Reason.INVALID_INPUT, f"target must be a 4x4 pose or a position, got shape {target.shape}"
            )
        upright_tolerance = BAND_FRACTION * tolerance if upright else None
        last = None
        ik_found = 0
        for attempt in range(max(1, attempts)):
            if attempt > 0 and (budget.left() <= 0.05 or budget.exhausted()):
                break
            t_ik = time.perf_counter()
            # the solution IK reaches from the start itself is the one most likely on the same
            # connected piece of the constraint manifold; the others (best manipulability
            # first for transport) widen the choice when it is not
            candidates = self.robot.ik(
                T,
                frame=frame,
                q_seed=q_start,
                n_solutions=1,
                objective="pose",
                upright_tolerance=upright_tolerance,
                rng=self.rng,
                max_restarts=0,
                **ik_options,
            )
            more = self.robot.ik(
                T,
                frame=frame,
                q_seed=q_start,
                n_solutions=n_candidates,
                objective=objective,
                upright_tolerance=upright_tolerance,
                rng=self.rng,
                **ik_options,
            )
            if objective != "pose":  # manipulability ascent often ends pinned at a limit: add plain solutions
                more += self.robot.ik(
                    T,
                    frame=frame,
                    n_solutions=n_candidates,
                    objective="pose",
                    upright_tolerance=upright_tolerance,
                    rng=self.rng,
                    **ik_options,
                )
            for q in more:
                if all(np.linalg.norm(q - c) > 1e-3 for c in candidates):
                    candidates.append(q)
            candidates = clear_of_limits_first(self.robot, candidates)
            ik_time = time.perf_counter() - t_ik
            ik_found += len(candidates)
            if not candidates:
                last = MotionResult.failure(
                    Reason.NO_IK,
                    f"no IK solution for the {frame} frame at {np.round(T[:3, 3], 3).tolist()}",
                    ik_time_s=ik_time,
                )
                continue
            # an even share of what is left: when RRTConnect is stuck, the goals are usually on
            # another piece of the constraint manifold, and fresh IK candidates help more than time
            share = max(0.05, budget.left() / (max(1, attempts) - attempt))
            last = self.plan_to_config(
                q_start,
                candidates,
                constrained=constrained,
                tolerance=tolerance,
                time_budget=share,
                carrying_liquid=carrying_liquid,
                planner=planner,
            )
            last.stats["ik_time_s"] = ik_time
            if last.ok or last.reason not in (
                Reason.NO_PATH,
                Reason.GOAL_IN_COLLISION,
                Reason.GOAL_VIOLATES_CONSTRAINT,
            ):
                break
        last.stats["attempts"] = attempt + 1
        last.stats["ik_candidates"] = ik_found
        last.stats["total_time_s"] = time.perf_counter() - t0
        last.stats["total_effort_s"] = budget.used()
        return last

    # ---- internals ---------------------------------------------------------------------
    def _within_limits(self, q) -> bool:
        return bool(np.all(q >= self.robot.lower - 1e-9) and np.all(q <= self.robot.upper + 1e-9))

    def _onto_band(self, space: _Space, q: np.ndarray) -> np.ndarray | None:
        """q itself if free, or its Newton projection into the OMPL constraint band."""
        if not space.constrained:
            return q
        projected = space.constraint.project_config(q)
        if projected is None or not space.is_valid(projected):
            return None
        return projected

    def _projected_line(
        self, space: _Space, q_start: np.ndarray, q_goal: np.ndarray, budget: effort.Budget | None = None
    ) -> np.ndarray | None:
        """The straight joint-space line from q_start to q_goal, each PROJECTION_DELTA step
        projected onto the constraint band, or None where a projection fails, leaves the
        limits or free space, or jumps (the projected curve must stay a continuous path).

        Why: the task planner's carries (pick -> pour) on the 7-DoF arm often start and end
        pinned near joint limits (the wrist joint 5 at +-2.9 rad), where the upright
        manifold is a thin sheet along the limit. RRTConnect's random samples rarely land
        in it (measured: such queries failed 1.5 + 0.5 s budgets, and 8 s), while the
        projected line between the two ends, when it exists, lies in it and costs a few
        dozen projections. None too once ``budget`` is spent.
        """
        step_count = max(2, int(math.ceil(float(np.linalg.norm(q_goal - q_start)) / PROJECTION_DELTA)))
        step = float(np.linalg.norm(q_goal - q_start)) / step_count
        states = [q_start]
        for k in range(1, step_count):
            if budget is not None and budget.exhausted():
                return None
            q = space.constraint.project_config(q_start + (q_goal - q_start) * (k / step_count))
            if q is None or not space.is_valid(q) or np.linalg.norm(q - states[-1]) > LINE_JUMP * step:
                return None
            states.append(q)
        if np.linalg.norm(q_goal - states[-1]) > LINE_JUMP * step:
            return None
        states.append(q_goal)
        return np.array(states)

    def _raised_carry(
        self, space: _Space, q_start: np.ndarray, q_goal: np.ndarray, budget: effort.Budget | None = None
    ) -> np.ndarray | None:
        """Lift the held vessel straight up, carry it across, lower it: three projected lines
        through the ends raised by one of ``RAISES_M`` (IK seeded at each end), or None.

        Why: the direct line from a beaker on the table to a pour over the hotplate's dish
        runs through the hotplate, and the 7-DoF arm's turned-over wrist leaves RRTConnect
        too thin a band to find the way over it (solubility_alum seed 0's carries: RRTConnect
        alone answered 3 of 22 in 5 s each; with this first, 16 of 22, mostly in 0.1-0.3 s
        whole queries). What a chemist does: lift first, then carry.
        """
        T_start, T_goal = self.robot.fk(q_start, self.frame), self.robot.fk(q_goal, self.frame)
        top = max(T_start[2, 3], T_goal[2, 3])
        for raise_m in RAISES_M:
            ends = []
            for q, T in ((q_start, T_start), (q_goal, T_goal)):
                T_up = T.copy()
                T_up[2, 3] = top + raise_m
                found = self.robot.ik(T_up, self.frame, q_seed=q, n_solutions=1, timeout=0.02, max_restarts=0)
                q_up = self._onto_band(space, found[0]) if found else None
                if q_up is None or self.robot.limit_margin(q_up) < PINNED_RAD:
                    break
                ends.append(q_up)
            if len(ends) < 2:
                continue
            pieces: list[np.ndarray] = []
            for a, b in ((q_start, ends[0]), (ends[0], ends[1]), (ends[1], q_goal)):
                piece = self._projected_line(space, a, b, budget)
                if piece is None:
                    break
                pieces.append(piece if not pieces else piece[1:])
            if len(pieces) == 3:
                return np.vstack(pieces)
            if budget is not None and budget.exhausted():
                return None
        return None

    def _choose_planner(self, space: _Space, requested: str) -> str:
        """Which OMPL planner answers this query.

        PRM* when this scene already has a roadmap (grown by ``warm_up`` or an explicit
        "prmstar" query) that is still small: its graph survives the query, so the next
        query in the same scene only connects its start and goal to it; that is the
        multi-query case the paper uses PRM* for. RRTConnect otherwise: for one query, two
        trees grown towards each other answer in tens of milliseconds, while a roadmap would
        first have to cover the space. Measured on tools/bench_constrained.py (panda8,
        scenario 1, seed 0): every roadmap edge on the projected space is a chain of
        projected, Python-checked states, so a roadmap that keeps growing makes each new
        start and goal dearer to connect (16 milestones a query; past ~150 milestones
        queries took seconds and 18 % failed in 4 s) while RRTConnect stayed at a 0.36 s
        median with none failed. Hence the cap: past ROADMAP_REUSE_LIMIT milestones
        "auto" returns to RRTConnect.
        """
        if requested != "auto":
            return requested
        if (
            space.roadmap is not None
            and space.roadmap_scene == self._scene_key()
            and space.roadmap.milestoneCount() <= ROADMAP_REUSE_LIMIT
        ):
            return "prmstar"
        return "rrtconnect"

    def _solve(self, space: _Space, which: str, q_start, q_goals, budget: effort.Budget, simplify: bool, info: dict):
        si = space.si
        # every OMPL random generator this query creates (planner, sampler, simplifier) is seeded from this planner's rng
        _reseed_ompl(self.rng)

        def problem(goals):
            pdef = ob.ProblemDefinition(si)
            pdef.addStartState(space.to_state(q_start))
            goal = ob.GoalStates(si)
            for g in goals:
                goal.addState(space.to_state(g))
            pdef.setGoal(goal)
            return pdef

        if which == "prmstar":
            pdef = self._solve_on_roadmap(space, problem, q_goals, budget, info)
        else:
            # RRTConnect samples among all goal candidates itself
            pdef = problem(q_goals)
            planner = og.RRTConnect(si)
            planner.setProblemDefinition(pdef)
            planner.setup()
            status = planner.solve(ob.PlannerTerminationCondition(budget.exhausted))
            if "Exact" not in str(status):
                pdef = None
        if pdef is None or not pdef.hasExactSolution():
            return None
        path = pdef.getSolutionPath()
        if simplify:
            # only moves that interpolate through the state space: on the projected space
            # that interpolation is geodesic, so shortcuts and smoothing keep the vessel
            # upright (partialShortcutPath edits single joints and would leave it)
            simplifier = og.PathSimplifier(si)
            # OMPL's shortcuts take no time limit, and on the projected space a rope shortcut
            # was seen to run for minutes (geodesic checks along an upright carry onto the
            # balance): once its effort is spent every state reads invalid, so no shortcut is
            # taken and the simplifier returns with the path it has
            space.valid_while = effort.Budget(max(SIMPLIFY_MIN_S, SIMPLIFY_FRACTION * budget.seconds))
            try:
                simplifier.reduceVertices(path)
                if space.constrained:
                    simplifier.ropeShortcutPath(path)
                else:
                    simplifier.partialShortcutPath(path)
                simplifier.reduceVertices(path)
                simplifier.smoothBSpline(path, 3)
            finally:
                space.valid_while = None
        path.interpolate()
        states = np.array([space.to_array(path.getState(i)) for i in range(path.getStateCount())])
        keep = np.concatenate([[True], np.linalg.norm(np.diff(states, axis=0), axis=1) > 1e-9])
        return states[keep]

    def _solve_on_roadmap(self, space: _Space, problem, q_goals, budget: effort.Budget, info: dict):
        """One PRM* query per goal candidate on the scene's persistent roadmap.

        One goal at a time because PRM* adds further goal states from its solution-checking
        thread, and that thread would then call the Python validity checker while solve()
        holds the GIL and joins it: a deadlock. With a single goal state it never does.
        """
        planner = self._roadmap(space)
        space.roadmap_queries += 1
        info["roadmap_milestones_before"] = int(planner.milestoneCount())
        info["roadmap_query"] = space.roadmap_queries
        found = None
        for k, g in enumerate(q_goals):
            if budget.exhausted():
                break
            share = budget.share(len(q_goals) - k)
            pdef = problem([g])
            pdef.setOptimizationObjective(space.roadmap_objective)
            planner.clearQuery()
            planner.setProblemDefinition(pdef)
            # OMPL's own timed condition, not a Python callback: PRM* checks its condition on its
            # roadmap thread too, which would wait for the GIL that solve() holds (a deadlock), and
            # that thread's validity checks charge its own meter, not this budget's
            status = planner.solve(float(max(share.seconds, 0.0)))
            if "Exact" in str(status) and pdef.hasExactSolution():
                found = pdef
                break
        info["roadmap_milestones_after"] = int(planner.milestoneCount())
        return found

    def warm_up(self, constrained: bool = True, tolerance: float = 0.1, duration: float = 1.0) -> int:
        """Grow this scene's PRM* roadmap for ``duration`` nominal seconds of effort; returns its size."""
        space = self._space(constrained, tolerance)
        roadmap = self._roadmap(space)
        roadmap.growRoadmap(float(duration))  # wall time, as PRM*'s queries (see _solve_on_roadmap)
        return int(roadmap.milestoneCount())

    def _roadmap(self, space: _Space):
        """This scene's PRM* on ``space``, made anew when the scene changed."""
        if space.roadmap is None or space.roadmap_scene != self._scene_key():
            # PRM* is anytime and takes its objective once, in setup(): with a cost
            # threshold of infinity every query stops at its first path
            space.roadmap_objective = ob.PathLengthOptimizationObjective(space.si)
            space.roadmap_objective.setCostThreshold(ob.Cost(math.inf))
            pdef = ob.ProblemDefinition(space.si)
            pdef.setOptimizationObjective(space.roadmap_objective)
            _reseed_ompl(self.rng)
            space.roadmap = og.PRMstar(space.si)
            space.roadmap.setProblemDefinition(pdef)
            space.roadmap.setup()
            space.roadmap_scene = self._scene_key()
            space.roadmap_queries = 0
        return space.roadmap


def _side_grasp_tool() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R_TCP_GRASPED
    return T


_QUIETED = False


def _reseed_ompl(rng: np.random.Generator) -> None:
    """Seed the OMPL random generators created next (by this query) from ``rng``.

    Why this and not a sampler of our own: OMPL gives every random generator it creates (a
    state sampler's, a planner's, a path simplifier's) a seed drawn from one process-wide
    seed generator, and the Python bindings (OMPL 2.0.1, nanobind) offer no hook to replace
    a space's state sampler (no setStateSamplerAllocator; a Python subclass's
    allocDefaultStateSampler is never called). Reseeding that generator right before a query
    builds its planner makes every draw of the query a function of ``rng``: OMPL's message
    that "changing seed now will not lead to deterministic sampling" is about generators
    created earlier, which a query does not use, so it is silenced for this call.
    """
    _set_ompl_seed(int(rng.integers(1, 2**31 - 1)))


def _set_ompl_seed(seed: int) -> None:
    """ou.RNG.setSeed without OMPL's message (see _reseed_ompl)."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(seed)
    finally:
        ou.setLogLevel(level)


def _quiet_ompl() -> None:
    """OMPL logs every query at INFO: keep user-facing output to warnings and errors."""
    global _QUIETED
    if not _QUIETED:
        ou.setLogLevel(ou.LogLevel.LOG_WARN)
        _QUIETED = True


_set_ompl_seed(OMPL_PROCESS_SEED)  # once at import, before chembt creates any OMPL object (see _reseed_ompl)
