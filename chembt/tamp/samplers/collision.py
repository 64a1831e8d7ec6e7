"""Collision tests: does a trajectory clear one movable vessel at one pose (``test-cfree-traj``),
do two vessels' footprints overlap (``test-cfree-pose``)."""

from __future__ import annotations

import numpy as np

from chembt.tamp.samplers.scene import PickPath, Pose, SceneModel
from chembt.tamp.streams import Provided, StreamFailure

POSE_GAP_M = 0.01  # two upright cylinders closer than their radii plus this overlap


class CollisionTests:
    """The arm (and what it holds) along a path against one movable vessel, in that vessel's probe world."""

    def __init__(self, model: SceneModel):
        self.model = model

    def provides(self) -> list[Provided]:
        return [
            Provided("test-cfree-traj", self.test_cfree_traj, cost=0.2),
            Provided("test-cfree-pose", self.test_cfree_pose, cost=0.05),
        ]

    def test_cfree_traj(self, path, other_id: str, pose: Pose):
        """The arm (and what it holds) along ``path`` stays clear of ``other_id`` standing at ``pose``."""
        hit = self.hit(path, other_id, pose.T)
        if hit is None:
            yield ()
            return
        self.model.blockers.add(other_id)
        what = (
            "approach to " + path.vessel
            if isinstance(path, PickPath)
            else ("carrying " + path.holding if path.holding else "free motion")
        )
        yield StreamFailure(
            f"{what} hits {other_id} at {np.round(pose.T[:2, 3], 3).tolist()} ({', '.join('-'.join(c) for c in hit)})"
        )

    def hit(self, path, other_id: str, T_other: np.ndarray) -> list | None:
        """The contacts where ``path`` (a PickPath or a Motion) first meets movable vessel
        ``other_id`` at ``T_other``; None when clear."""
        model = self.model
        world = model.probe_worlds.get(other_id)
        if world is None:  # a fixed vessel: already in every planning world
            return None
        if isinstance(path, PickPath):
            if path.vessel == other_id:
                return None  # the vessel being grasped is meant to be touched
            states = path.check_states
            held, grasp = path.vessel, path.grasp
        else:
            if path.holding == other_id:
                return None
            states = [(q, path.holding is not None) for q in path.check_states]
            held, grasp = path.holding, path.grasp
        model.put(world, other_id, T_other)
        attached = False
        try:
            for q, holding in states:
                if holding and not attached and held is not None:
                    world.attach_vessel(model.lab.vessels[held], grasp.side)
                    attached = True
                if world.in_collision(q):
                    return world.contacts(q, first=True) or [("robot", other_id)]
        finally:
            if attached:
                world.detach()
        return None

    def blocked_by(self, path) -> frozenset:
        """The movable vessels, where they stand now, that ``path`` runs into."""
        model = self.model
        return frozenset(vid for vid in model.movable if self.hit(path, vid, model.scene.poses[vid]) is not None)

    def test_cfree_pose(self, vessel_id: str, pose: Pose, other_id: str, other_pose: Pose):
        """Two upright cylinders overlap when their axes are closer than their radii (plus 1 cm)."""
        if vessel_id == other_id:
            yield ()
            return
        vessels = self.model.lab.vessels
        a, b = vessels[vessel_id], vessels[other_id]
        d = float(np.hypot(*(pose.T[:2, 3] - other_pose.T[:2, 3])))
        if d >= a.radius_m + b.radius_m + POSE_GAP_M:
            yield ()
