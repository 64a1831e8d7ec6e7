"""Motions: empty-handed (``plan-free-motion``) and carrying a vessel, upright while it holds
anything (``plan-holding-motion``); OMPL through chembt.motion, timed by Ruckig."""

from __future__ import annotations

import math
import time
from contextlib import contextmanager

import numpy as np

from chembt.motion.checks import check_trajectory
from chembt.motion.planner import MotionPlanner, MotionResult, Reason
from chembt.motion.timing import TimingError, time_path
from chembt.motion.trajectory import reversed_trajectory, thinned_path
from chembt.tamp.samplers.scene import TOLERANCE_RAD, Conf, Grasp, Motion, SceneModel
from chembt.tamp.streams import Provided, StreamFailure

MOTION_BUDGET_S = 1.5
DRAW_IN_M = (0.08, 0.15)  # how far a drawn-in carry brings the held vessel towards the base's axis at each end
DRAW_IN_SHARE = 0.1  # each of its three pieces gets this share of the motion budget


class MotionSampler:
    """Motions between two configurations, planned among the vessels as they stand, else against
    the fixed scene only; a motion already planned the other way is reused backwards."""

    def __init__(self, model: SceneModel, motion_budget_s: float = MOTION_BUDGET_S):
        self.model = model
        self.motion_budget_s = motion_budget_s
        rng = model.rng
        self.static_planner = MotionPlanner(
            model.robot, model.static_world, rng=int(rng.integers(1 << 30)), planner="rrtconnect"
        )
        self.scene_planner = MotionPlanner(
            model.robot, model.scene_world, rng=int(rng.integers(1 << 30)), planner="rrtconnect"
        )
        self._motions: dict[tuple, list] = {}  # (id q1, id q2, id grasp) -> motions planned

    def provides(self) -> list[Provided]:
        return [
            Provided("plan-free-motion", self.plan_free, cost=5.0, prefix="t"),
            Provided("plan-holding-motion", self.plan_holding, cost=6.0, prefix="t"),
        ]

    def scene_changed(self) -> None:
        """The scene world's vessels moved: its planner's roadmaps are stale."""
        self.scene_planner.scene_changed()

    def plan_free(self, q1: Conf, q2: Conf):
        """An empty-handed motion: among the vessels as they stand, else against the fixed scene only."""
        if np.allclose(q1.q, q2.q):
            return
        yield from self._planned_backwards(q1, q2, None)
        for attempt in self._attempts():
            result = attempt(
                lambda planner, budget: planner.plan_to_config(q1.q, q2.q, constrained=False, time_budget=budget)
            )
            if result.ok:
                yield (
                    self._remember(
                        q1,
                        q2,
                        None,
                        Motion(result.trajectory, None, None, False, thinned_path(result.trajectory.positions)),
                    ),
                )
            else:
                yield StreamFailure(f"free motion: {result.reason.value}: {result.message}")

    def plan_holding(self, q1: Conf, q2: Conf, vessel_id: str, grasp: Grasp):
        """Carrying a vessel: upright within 0.1 rad when it holds anything (the paper's constraint)."""
        if np.allclose(q1.q, q2.q):
            return
        model = self.model
        vessel = model.lab.vessels[vessel_id]
        filled = model.scene.filled(vessel_id)
        liquid = model.scene.liquid(vessel_id)
        yield from self._planned_backwards(q1, q2, grasp)

        @contextmanager
        def holding(planner):
            world = planner.world
            had = vessel_id in world.names
            world.attach_vessel(vessel, grasp.side)
            planner.scene_changed()
            try:
                yield
            finally:
                world.detach()
                if had:
                    model.restore(world, vessel_id)
                planner.scene_changed()

        def plan(planner, budget):
            with holding(planner):
                return planner.plan_to_config(
                    q1.q, q2.q, constrained=filled, tolerance=TOLERANCE_RAD, time_budget=budget, carrying_liquid=liquid
                )

        def drawn_in(planner):
            with holding(planner):
                return self._drawn_in_carry(planner, q1.q, q2.q, filled, liquid)

        for attempt in self._attempts(drawn_in if filled else None):
            result = attempt(plan)
            if result.ok:
                motion = Motion(result.trajectory, vessel_id, grasp, filled, thinned_path(result.trajectory.positions))
                yield (self._remember(q1, q2, grasp, motion),)
            else:
                yield StreamFailure(
                    f"{'upright ' if filled else ''}motion holding {vessel_id}: {result.reason.value}: {result.message}"
                )

    def _record(self, result) -> None:
        stats = self.model.stats
        stats["motion_plans"] += 1
        stats["motion_time_s"] += result.stats.get("total_time_s", result.stats.get("plan_time_s", 0.0))

    def _remember(self, q1: Conf, q2: Conf, grasp, motion: Motion) -> Motion:
        self._motions.setdefault((id(q1), id(q2), id(grasp)), []).append(motion)
        return motion

    def _planned_backwards(self, q1: Conf, q2: Conf, grasp):
        """Motions already planned from q2 to q1 (same grasp), run backwards: no new planning."""
        stats = self.model.stats
        for motion in list(self._motions.get((id(q2), id(q1), id(grasp)), ())):
            stats["motions_reversed"] = stats.get("motions_reversed", 0) + 1
            backwards = Motion(
                reversed_trajectory(motion.trajectory),
                motion.holding,
                motion.grasp,
                motion.constrained,
                None if motion.check_states is None else motion.check_states[::-1].copy(),
            )
            yield (self._remember(q1, q2, grasp, backwards),)

    def _drawn_in_carry(self, planner, q_start, q_goal, constrained: bool, liquid: bool) -> MotionResult:
        """Carry the held vessel in towards the base's axis, across, and out again (three upright
        pieces, each the motion planner's own query), or a failure.

        Why: the straight upright carry from the balance to a pour over the hotplate's dish on the
        cluttered bench runs the water beaker into a 22 cm stock bottle beside the hotplate, too tall
        to lift over; RRTConnect found no way round it in 1.5 + 0.5 s, 15 times (28 of the plan's 34 s
        of effort). Drawn 8 cm in at both ends, the three pieces are projected lines (0.02 s)."""
        robot = self.model.robot
        t0 = time.perf_counter()
        budget = DRAW_IN_SHARE * self.motion_budget_s
        for draw_m in DRAW_IN_M:
            ends = [self._drawn_in(q, draw_m) for q in (q_start, q_goal)]
            if ends[0] is None or ends[1] is None:
                continue
            pieces: list[np.ndarray] = []
            for a, b in ((q_start, ends[0]), (ends[0], ends[1]), (ends[1], q_goal)):
                result = planner.plan_to_config(
                    a, b, constrained=constrained, tolerance=TOLERANCE_RAD, time_budget=budget, carrying_liquid=liquid
                )
                if not result.ok or result.path is None:
                    break
                pieces.append(result.path if not pieces else result.path[1:])
            if len(pieces) < 3:
                continue
            path = np.vstack(pieces)
            meta = {"constrained": constrained, "tolerance_rad": TOLERANCE_RAD, "link": planner.frame}
            meta.update({"upright_axis_in_link": list(planner.vessel_axis), "carrying_liquid": liquid})
            try:
                traj = time_path(robot, path, carrying_liquid=liquid, meta={**meta, "planner": "drawn-in carry"})
            except TimingError:
                continue
            if check_trajectory(
                robot, planner.world, traj, constrained, TOLERANCE_RAD, frame=planner.frame, axis=planner.vessel_axis
            ):
                continue
            stats = {"planner": "drawn-in carry", "draw_in_m": draw_m, "total_time_s": time.perf_counter() - t0}
            return MotionResult(True, Reason.OK, f"drawn-in carry: {len(path)} states", path, traj, stats)
        return MotionResult.failure(
            Reason.NO_PATH, "drawn-in carry: no way in towards the base", total_time_s=time.perf_counter() - t0
        )

    def _drawn_in(self, q, draw_m: float):
        """``q``'s TCP pose moved ``draw_m`` towards the base's axis, level (IK seeded at ``q``), or None."""
        robot = self.model.robot
        T = robot.fk(q, "tcp")
        reach = math.hypot(T[0, 3], T[1, 3])
        if reach - draw_m < 0.5 * reach:
            return None
        T[:2, 3] *= (reach - draw_m) / reach
        found = robot.ik(T, "tcp", q_seed=q, n_solutions=1, timeout=0.02, max_restarts=0)
        if not found or not robot.on_side_grasp_branch(found[0]):
            return None
        return found[0]

    def _attempts(self, drawn_in=None):
        """How a motion is sought, one stream call each: among the vessels as they stand
        (a short try, then, for an upright carry, one drawn in towards the base, then a longer
        try: sampling-based planners fail at random), then against the fixed scene only (a path
        the collision tests may find blocked)."""

        def among_vessels(plan):
            result = plan(self.scene_planner, self.motion_budget_s / 3)
            self._record(result)
            if not result.ok and result.reason.value == "no_path" and drawn_in is not None:
                result = drawn_in(self.scene_planner)
                self._record(result)
            if not result.ok and result.reason.value == "no_path":
                result = plan(self.scene_planner, self.motion_budget_s)
                self._record(result)
            elif not result.ok and result.reason.value in ("start_in_collision", "goal_in_collision"):
                result = fixed_only(plan)  # an end is meant to be where a vessel stands now
            return result

        def fixed_only(plan):
            result = plan(self.static_planner, self.motion_budget_s)
            self._record(result)
            return result

        return (among_vessels, fixed_only)
