"""Grasps: side grasps of a vessel, from its geometry alone (``sample-grasp``)."""

from __future__ import annotations

from chembt.robots import side_grasp
from chembt.tamp.samplers.scene import Grasp, SceneModel
from chembt.tamp.streams import Provided, StreamFailure

MIN_GRASP_HEIGHT_M = 0.04  # the hand's lower edge stays above the vessel's support
GRASP_FRACTIONS = (0.5, 0.7)  # grasp heights tried, as fractions of the vessel's height


class GraspSampler:
    """Side grasps, lowest first: about half the vessel's height, the hand clear of its support."""

    def __init__(self, model: SceneModel):
        self.model = model

    def provides(self) -> list[Provided]:
        return [Provided("sample-grasp", self.sample, cost=0.1, prefix="g")]

    def sample(self, vessel_id: str):
        vessel = self.model.lab.vessels[vessel_id]
        made = False
        heights: list[float] = []
        for fraction in GRASP_FRACTIONS:
            height = min(max(fraction * vessel.height_m, MIN_GRASP_HEIGHT_M), vessel.height_m - 0.01)
            if any(abs(height - h) < 0.008 for h in heights):
                continue
            heights.append(height)
            try:
                grasp = side_grasp(vessel.radius_m, height)
            except ValueError as exc:
                yield StreamFailure(f"{vessel_id}: {exc}")
                return
            made = True
            yield (Grasp(vessel_id, grasp),)
        if not made:
            yield StreamFailure(f"{vessel_id}: no side grasp")
