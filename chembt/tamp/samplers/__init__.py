"""The chemlab domain's samplers, one object per job over one shared scene model.

As in MoveIt Task Constructor, where each stage is one generator or one connector over a
shared planning scene, each sampler here does one thing and says which stream of
``domains/chemlab/streams.pddl`` it serves (``provides()``; chembt.tamp.streams.wire binds
them by name):

==========================  =================================  =========================
module                      sampler                            streams
==========================  =================================  =========================
:mod:`.grasp`               :class:`GraspSampler`              sample-grasp
:mod:`.placement`           :class:`PlacementSampler`          sample-placement, sample-placement-on
:mod:`.ik`                  :class:`IKSampler`                 inverse-kinematics
:mod:`.pour`                :class:`PourSampler`               sample-pour
:mod:`.view`                :class:`ViewSampler`               sample-view
:mod:`.motion`              :class:`MotionSampler`             plan-free-motion, plan-holding-motion
:mod:`.collision`           :class:`CollisionTests`            test-cfree-traj, test-cfree-pose
==========================  =================================  =========================

:mod:`.scene` holds what they share: the :class:`Scene` (where things are between goals),
the :class:`SceneModel` (robot, lab, collision worlds, the one random stream) and the values
the samplers make (:class:`Pose`, :class:`Grasp`, :class:`Conf`, :class:`PickPath`,
:class:`Motion`). Each sampler is the real thing: IK with pinocchio (``chembt.robots``),
collision checks with python-fcl (``chembt.collision``), motions with OMPL timed by Ruckig
(``chembt.motion``).

    samplers = ChemlabSamplers(robot, lab, Scene.from_lab(lab, robot.home), rng=seed)
    streams = load_streams(domain_file("chemlab/streams.pddl"), *wire(samplers.providers()))
"""

from __future__ import annotations

from chembt.tamp.samplers.collision import CollisionTests
from chembt.tamp.samplers.grasp import GraspSampler
from chembt.tamp.samplers.ik import IKSampler
from chembt.tamp.samplers.motion import MOTION_BUDGET_S, MotionSampler
from chembt.tamp.samplers.placement import PlacementSampler
from chembt.tamp.samplers.pour import PourSampler
from chembt.tamp.samplers.scene import TOLERANCE_RAD, Conf, Grasp, Motion, PickPath, Pose, Scene, SceneModel
from chembt.tamp.samplers.view import ViewSampler


class ChemlabSamplers:
    """Every chemlab sampler for one robot in one lab, over one scene model.

    The samplers are built in a fixed order (the motion planners draw their seeds from the
    model's random stream first), so that a seed plans the same way every time.
    """

    def __init__(self, robot, lab, scene: Scene, rng=None, motion_budget_s: float = MOTION_BUDGET_S):
        self.model = SceneModel(robot, lab, scene, rng)
        self.motions = MotionSampler(self.model, motion_budget_s)
        self.grasps = GraspSampler(self.model)
        self.collisions = CollisionTests(self.model)
        self.ik = IKSampler(self.model, self.grasps, self.collisions)
        self.placements = PlacementSampler(self.model, self.ik)
        self.pours = PourSampler(self.model)
        self.views = ViewSampler(self.model)

    def providers(self) -> tuple:
        """The samplers, each of which ``provides()`` the streams it serves."""
        return (self.grasps, self.placements, self.ik, self.pours, self.views, self.motions, self.collisions)

    def scene_updated(self) -> None:
        """The scene's poses changed (a goal was planned): move the scene world's vessels, drop stale roadmaps."""
        self.model.scene_updated()
        self.motions.scene_changed()
        self.placements.scene_changed()

    def serve(self, serving=frozenset(), clearing=frozenset()) -> None:
        """While vessels are moved out of a stock's way: placements leave approaches to ``serving`` (the stock,
        the blockers still to move) free of the vessels set down; ``clearing``: the vessels being moved
        (PlacementSampler.serve). No arguments: clearing is over."""
        self.placements.serve(serving, clearing)

    def obstruction(self, vessel_id: str) -> frozenset:
        return self.ik.obstruction(vessel_id)

    @property
    def movable(self) -> set[str]:
        return self.model.movable

    @property
    def blockers(self) -> set[str]:
        return self.model.blockers

    @property
    def keep_clear(self) -> set[str]:
        return self.model.keep_clear

    @property
    def stats(self) -> dict:
        return self.model.stats


__all__ = [
    "ChemlabSamplers",
    "SceneModel",
    "Scene",
    "Pose",
    "Grasp",
    "Conf",
    "PickPath",
    "Motion",
    "TOLERANCE_RAD",
    "MOTION_BUDGET_S",
    "GraspSampler",
    "PlacementSampler",
    "IKSampler",
    "PourSampler",
    "ViewSampler",
    "MotionSampler",
    "CollisionTests",
]
