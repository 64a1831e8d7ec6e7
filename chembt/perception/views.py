"""Where to put the in-hand camera to see a vessel's tag, and the look itself.

A view is a camera pose that looks at a tag from a working distance along (a tilted
version of) the tag's outward normal, computed from the vessel's nominal or last known
pose. Several candidates per tag (distance, elevation, roll about the optical axis,
which costs nothing for detection) give IK a choice.

:class:`Look` is a non-blocking state machine — move the camera to each view in turn,
let the arm settle, take an image, add its detections to a SceneEstimator — that the
behaviour tree ticks (RefineBeforeGrasp) and that :func:`run_look` drives to the end for
the look-around before planning.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from chembt.geometry import rot_z
from chembt.perception.scene import SceneEstimator
from chembt.world.layout import CameraSpec, Vessel
from chembt.world.markers import tag_pose_in_vessel

if TYPE_CHECKING:  # the annotation only: importing chembt.bt would load the executive with perception
    from chembt.bt.protocols import BackendLike


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """Camera pose at ``eye`` with its optical axis (z) through ``target``.

    With roll 0 the image's x axis is horizontal (y points down the scene); ``roll``
    turns the camera about its optical axis.
    """
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(z, up) if abs(z @ up) < 0.999 else np.array([0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z]) @ rot_z(roll)  # turned about the optical axis
    T[:3, 3] = eye
    return T


def tag_views(
    vessel: Vessel,
    vessel_pose: np.ndarray | None = None,
    distances=(0.35, 0.28, 0.45),
    elevations_deg=(35.0, 50.0, 20.0),
    azimuths_deg=(0.0, 25.0, -25.0),
    rolls_deg=(0.0, 90.0, -90.0, 180.0),
) -> list[np.ndarray]:
    """Candidate camera poses that see ``vessel``'s tag, best first.

    Consecutive candidates differ in azimuth (around the tag's normal) before they differ
    in roll: views from different sides average out the tag's orientation error, which
    dominates a side tag's vessel-centre error (radius x yaw error).
    """
    T_tag = (vessel.pose if vessel_pose is None else vessel_pose) @ tag_pose_in_vessel(vessel)
    centre, normal = T_tag[:3, 3], T_tag[:3, 2]
    horizontal = normal - normal[2] * np.array([0.0, 0.0, 1.0])
    if np.linalg.norm(horizontal) < 0.3:
        # A tag facing up (a dish's lid): look down on it steeply, from the robot's side.
        toward_robot = -np.array([centre[0], centre[1], 0.0])
        horizontal = toward_robot / max(np.linalg.norm(toward_robot), 1e-9)
        elevations_deg = tuple(90.0 - 0.5 * (90.0 - e) for e in elevations_deg)
    h0 = horizontal / np.linalg.norm(horizontal)
    up = np.array([0.0, 0.0, 1.0])
    views = []
    for roll in rolls_deg:
        for d in distances:
            for elevation in elevations_deg:
                e = math.radians(elevation)
                for azimuth in azimuths_deg:
                    a = math.radians(azimuth)
                    h = rot_z(a) @ h0  # turned about the vertical by the azimuth
                    direction = math.cos(e) * h + math.sin(e) * up
                    views.append(look_at(centre + d * direction, centre, math.radians(roll)))
    return views


def tcp_for_camera(T_world_camera: np.ndarray, camera: CameraSpec) -> np.ndarray:
    """The pose of the camera's link that puts the camera at ``T_world_camera``."""
    return T_world_camera @ np.linalg.inv(camera.T_link_camera)


@dataclass
class Look:
    """Visit views one after another and feed what the camera sees to a SceneEstimator.

    ``views`` are (vessel id, camera pose) pairs: a view meant for a vessel that has
    already been seen ``min_views`` times (often from another vessel's view) is skipped.
    ``move_to(T_world_camera) -> trajectory or None`` plans a motion (the caller owns
    the planner); each tick advances one small step, so a behaviour tree stays live.
    Succeeds when every vessel in ``wanted`` has been seen at least ``min_views`` times
    or the views run out (then ``missing`` says which were not seen).
    """

    backend: BackendLike
    estimator: SceneEstimator
    views: list[tuple[str | None, np.ndarray]]
    move_to: Callable[[np.ndarray], Any]  # T_world_camera -> trajectory or None
    wanted: tuple[str, ...] = ()
    min_views: int = 1
    settle_s: float = 0.2
    seen_stamps: list[float] = field(default_factory=list)
    _index: int = 0
    _state: str = "plan"
    _settle_until: float = 0.0
    failures: int = 0

    def _seen_enough(self, vessel_id: str) -> bool:
        return len(self.estimator.observations.get(vessel_id, [])) >= self.min_views

    def satisfied(self) -> bool:
        return bool(self.wanted) and all(self._seen_enough(v) for v in self.wanted)

    @property
    def missing(self) -> list[str]:
        return self.estimator.missing(self.wanted)

    def tick(self) -> str:
        """ "running", "success" (all wanted vessels seen) or "failure" (views exhausted)."""
        arm, clock = self.backend.arm, self.backend.clock
        if self.satisfied():
            return "success"
        if self._index >= len(self.views):
            return "failure" if self.wanted else "success"
        if self._state == "plan":
            target, T_view = self.views[self._index]
            if target is not None and self._seen_enough(target):
                self._index += 1
                return "running"
            trajectory = self.move_to(T_view)
            if trajectory is None:
                self.failures += 1
                self._index += 1
                return "running"
            arm.follow(trajectory)
            self._state = "moving"
        elif self._state == "moving":
            if not arm.is_following():
                self._state = "settling"
                self._settle_until = clock.now() + self.settle_s
        elif self._state == "settling" and clock.now() >= self._settle_until:
            camera = self.backend.camera
            image = camera.capture()
            intr = camera.intrinsics()
            self.estimator.add_image(image.rgb, intr.K, intr.dist, camera.pose(), image.stamp)
            self.seen_stamps.append(image.stamp)
            self._index += 1
            self._state = "plan"
        return "success" if self.satisfied() else "running"


def run_look(look: Look, max_sim_s: float = 120.0) -> str:
    """Drive a Look to its end, stepping the backend at its control period."""
    backend = look.backend
    start = backend.clock.now()
    status = look.tick()
    while status == "running":
        if backend.clock.now() - start > max_sim_s:
            return "failure"
        backend.step(backend.control_period)
        status = look.tick()
    return status
