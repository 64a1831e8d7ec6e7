"""Perception on a running backend: the look-around before planning, and a second look before a grasp.

:class:`Perception` owns a SceneEstimator and knows how to get the camera somewhere:
IK for the camera's link (``lab.camera.link``, with the hand-eye mount inverted), then a
collision-free motion from the motion planner. Views come from the vessel's nominal pose
(the layout) for the first look and from the latest estimate for a refinement; what is
reported is only what the camera saw.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from chembt.perception.scene import SceneEstimator, VesselEstimate
from chembt.perception.views import Look, run_look, tag_views, tcp_for_camera


@dataclass
class LookReport:
    estimates: dict[str, VesselEstimate]
    missing: list[str]
    images: int
    unreachable_views: int
    sim_time_s: float
    events: list[dict] = field(default_factory=list)


class Perception:
    """Finds vessels by their tags with the in-hand camera of ``backend``.

    ``planner`` is a chembt.motion.MotionPlanner over the lab's collision world; motions
    to views are free (unconstrained) moves, so the gripper must be empty.
    """

    def __init__(
        self,
        backend,
        robot,
        planner,
        lab,
        estimator: SceneEstimator | None = None,
        ik_candidates: int = 3,
        time_budget_s: float = 1.0,
    ):
        self.backend = backend
        self.robot = robot
        self.planner = planner
        self.lab = lab
        self.estimator = estimator or SceneEstimator(lab)
        self.ik_candidates = ik_candidates
        self.time_budget_s = time_budget_s
        self._T_base_world = np.linalg.inv(lab.robot.base)
        self.priors: dict[str, np.ndarray] = {}  # where the robot set a vessel down: where to look for it next

    def moved(self, vessel_id: str, pose) -> None:
        """The robot set the vessel down at ``pose``: what was seen of it is stale, and the next look aims there."""
        self.estimator.forget(vessel_id)
        self.priors[vessel_id] = np.asarray(pose, dtype=float)

    def move_camera(self, T_world_camera: np.ndarray):
        """A timed trajectory that puts the camera at ``T_world_camera``, or None when none is found."""
        camera = self.lab.camera
        T_base_link = self._T_base_world @ tcp_for_camera(T_world_camera, camera)
        q_now = self.backend.arm.joint_state().positions
        goals = self.robot.ik(T_base_link, camera.link, q_seed=q_now, n_solutions=self.ik_candidates, timeout=0.05)
        if not goals:
            return None
        result = self.planner.plan_to_config(q_now, goals, constrained=False, time_budget=self.time_budget_s)
        return result.trajectory if result.ok else None

    def look(self, vessel_ids, close: bool = False, min_views: int = 3, max_views_per_vessel: int = 4) -> Look:
        """A Look (tick it) that views each vessel's tag until seen ``min_views`` times.

        ``close`` looks from nearer (0.28 m) around the latest estimate, as a refinement
        before grasping does; otherwise views come from the layout's nominal poses.
        """
        per_vessel = []
        for vid in vessel_ids:
            vessel = self.lab.vessels[vid]
            pose = None
            if close and (est := self.estimator.estimate(vid)) is not None:
                pose = est.pose
            elif vid in self.priors:
                pose = self.priors[vid]
            distances = (0.28, 0.33) if close else (0.35, 0.42, 0.3)
            candidates = tag_views(vessel, pose, distances=distances)
            per_vessel.append([(vid, T) for T in candidates[: max_views_per_vessel * 3]])
        # Round robin: every vessel gets its first view before any gets a second.
        views = [view for round_ in zip(*per_vessel) for view in round_] if per_vessel else []
        if close:
            for vid in vessel_ids:
                self.estimator.forget(vid)
        return Look(
            self.backend, self.estimator, views, self.move_camera, wanted=tuple(vessel_ids), min_views=min_views
        )

    def look_around(self, vessel_ids, min_views: int = 3, max_sim_s: float = 300.0) -> LookReport:
        """Drive a look at every vessel in ``vessel_ids`` to its end (before planning)."""
        start = self.backend.clock.now()
        look = self.look(vessel_ids, min_views=min_views)
        run_look(look, max_sim_s=max_sim_s)
        return LookReport(
            estimates={vid: e for vid in vessel_ids if (e := self.estimator.estimate(vid)) is not None},
            missing=look.missing,
            images=len(look.seen_stamps),
            unreachable_views=look.failures,
            sim_time_s=self.backend.clock.now() - start,
        )

    def refine(self, vessel_id: str, max_sim_s: float = 60.0) -> VesselEstimate | None:
        """Look again from close by and return the updated estimate (None: not seen)."""
        look = self.look([vessel_id], close=True, min_views=1)
        run_look(look, max_sim_s=max_sim_s)
        return self.estimator.estimate(vessel_id)


class _RefineLook:
    """A close look at one vessel, in the shape RefineBeforeGrasp ticks: ``tick()`` then ``pose``."""

    def __init__(self, perception: Perception, vessel_id: str):
        self.vessel_id = vessel_id
        self._perception = perception
        self._look = perception.look([vessel_id], close=True, min_views=1)

    def tick(self) -> str:
        return self._look.tick()

    @property
    def pose(self):
        est = self._perception.estimator.estimate(self.vessel_id)
        return None if est is None else est.pose


def refine_hook(backend, lab, robot, planner, perception: Perception | None = None):
    """The ``context.perception`` hook of the executive: ``vessel_id -> a look in progress``.

    Returns None when there is no planner to move the camera with (no refinement then).
    """
    if planner is None:
        return None
    perception = perception or Perception(backend, robot, planner, lab)

    def perceive(vessel_id: str):
        if vessel_id not in lab.vessels or lab.vessels[vessel_id].tag_id is None:
            return None
        return _RefineLook(perception, vessel_id)

    perceive.perception = perception  # type: ignore[attr-defined]  # a function attribute mypy does not model: the Perception behind the hook
    return perceive


def perceived_lab(lab, estimates: dict[str, VesselEstimate]):
    """A copy of ``lab`` whose vessel poses are the perceived ones (the others unchanged)."""
    seen = copy.copy(lab)
    seen.vessels = {vid: copy.copy(v) for vid, v in lab.vessels.items()}
    for vid, est in estimates.items():
        if vid in seen.vessels:
            seen.vessels[vid].pose = est.pose.copy()
    return seen
