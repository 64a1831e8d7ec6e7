"""Grasps: side grasps of a vessel, from its geometry and what it holds (``sample-grasp``).

The heights come from chembt.world.glassware.grasp_heights: the lowest with the finger pads
just above the filled vessel's centre of mass, then one higher up the wall, all within the
window where the robot's wrist and hand clear the vessel's support and the pads bear on its wall. A
vessel no upright side grasp can carry (wider than the open hand takes, too short, too
heavy: glassware.carry_problems) gets the reason, which the planner reports.
"""

from __future__ import annotations

from chembt.robots import side_grasp
from chembt.tamp.samplers.scene import Grasp, SceneModel
from chembt.tamp.streams import Provided, StreamFailure
from chembt.world.glassware import carry_problems, grasp_heights, grasp_window


class GraspSampler:
    """Side grasps, lowest first: the pads above the filled vessel's centre of mass, the hand clear of its support.

    The same grasp objects every time for a vessel with the same fill, and a record of those handed to the
    task planner (:meth:`bound`): a spot to set a vessel down is reached by the grasp the plan then holds it
    with, not by one the planner has not got (chembt.tamp.samplers.placement)."""

    def __init__(self, model: SceneModel):
        self.model = model
        self._made: dict[tuple[str, tuple[float, ...]], list[Grasp]] = {}
        self._offered: dict[str, list[Grasp]] = {}  # vessel -> the grasps the streams handed to the planner

    def provides(self) -> list[Provided]:
        return [Provided("sample-grasp", self.sample, cost=0.1, prefix="g")]

    def sample(self, vessel_id: str):
        """The ``sample-grasp`` stream: :meth:`grasps`, each recorded as the planner's when handed over."""
        made = self.grasps(vessel_id)
        if isinstance(made, StreamFailure):
            yield made
            return
        offered = self._offered.setdefault(vessel_id, [])
        for grasp in made:
            if all(grasp is not g for g in offered):
                offered.append(grasp)
            yield (grasp,)

    def grasps(self, vessel_id: str) -> list[Grasp] | StreamFailure:
        """``vessel_id``'s side grasps as it is filled now, lowest first, or why it has none."""
        vessel = self.model.lab.vessels[vessel_id]
        robot = self.model.robot.name
        problems = carry_problems(vessel, robot)
        if problems:
            return StreamFailure(f"{vessel_id}: no upright side grasp carries it: {'; '.join(problems)}")
        scene = self.model.scene
        liquid_ml = sum(scene.liquids.get(vessel_id, {}).values())
        solid_g = sum(scene.solids.get(vessel_id, {}).values())
        heights = tuple(grasp_heights(vessel, liquid_ml, solid_g, robot))
        if not heights:
            lo, hi = grasp_window(vessel.height_m, robot)
            return StreamFailure(f"{vessel_id}: no side grasp between {1000 * lo:.0f} and {1000 * hi:.0f} mm")
        key = (vessel_id, heights)
        if key not in self._made:
            self._made[key] = [Grasp(vessel_id, side_grasp(vessel.radius_m, h)) for h in heights]
        return self._made[key]

    def bound(self, vessel_id: str) -> list[Grasp]:
        """The grasps of ``vessel_id`` (as filled now) a plan can hold it by: those the planner has been
        handed, or, before it has any, the first one it will get (a plan holds a vessel it sets down by the
        grasp it picked it up with)."""
        made = self.grasps(vessel_id)
        if isinstance(made, StreamFailure):
            return []
        offered = self._offered.get(vessel_id, [])
        return [g for g in made if any(g is o for o in offered)] or made[:1]
