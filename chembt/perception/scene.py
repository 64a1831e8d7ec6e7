"""Vessel poses from AprilTag detections, fused over several views.

Each detection of a vessel's tag gives one observation of the vessel's pose:
``T_world_vessel = T_world_camera @ T_camera_tag @ inv(T_vessel_tag)``, with the tag's
place on the vessel from :func:`chembt.world.markers.tag_pose_in_vessel` (the same
function the simulator uses to stick the tag on). Observations are fused robustly: the
median position, observations further than ``outlier_m`` from it dropped, the rest
averaged with weights that favour close views (corner noise grows with distance squared).

Vessels stand on level surfaces, and that prior is used twice: of the two poses a planar
tag admits (IPPE's ambiguity), the one that leaves the vessel upright is kept, and the
vessel's pose is rebuilt upright around the tag's centre (only the yaw is taken from the
tag's orientation), so an orientation error does not swing the vessel's origin on the
lever arm between tag and bottom centre. The raw tilt is kept for diagnostics. A vessel
that no view has seen is reported missing, never guessed from the layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from chembt.perception.apriltag import TagDetection, detect_tags
from chembt.world.layout import Lab, pose_matrix
from chembt.world.markers import tag_pose_in_vessel


def _upright_about_tag(T_world_vessel: np.ndarray, T_tag_vessel: np.ndarray) -> np.ndarray:
    """The upright vessel pose closest to ``T_world_vessel`` that keeps the tag's centre where it was seen.

    The yaw is the least-squares rotation about the vertical of the observed orientation.
    """
    R = T_world_vessel[:3, :3]
    yaw = math.atan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1])
    upright = pose_matrix((0.0, 0.0, 0.0), yaw)
    tag_centre = (T_world_vessel @ np.linalg.inv(T_tag_vessel))[:3, 3]
    T_vessel_tag_offset = np.linalg.inv(T_tag_vessel)[:3, 3]  # the tag's centre in the vessel frame
    upright[:3, 3] = tag_centre - upright[:3, :3] @ T_vessel_tag_offset
    return upright


@dataclass(frozen=True)
class Observation:
    vessel_id: str
    T_world_vessel: np.ndarray
    distance_m: float
    reprojection_error_px: float
    stamp: float
    tilt_rad: float = 0.0  # how far from upright the tag said the vessel was
    T_world_tag: np.ndarray | None = None  # the tag's pose as seen (the candidate kept)


@dataclass(frozen=True)
class VesselEstimate:
    vessel_id: str
    pose: np.ndarray  # 4x4, upright, bottom centre in the world
    n_views: int  # observations kept after outlier rejection
    n_rejected: int
    spread_m: float  # RMS distance of the kept observations from the fused position
    tilt_rad: float  # how far from upright the raw observations were, on average


@dataclass
class SceneEstimator:
    lab: Lab
    outlier_m: float = 0.01
    max_reprojection_px: float = 2.0
    observations: dict[str, list[Observation]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._by_tag = {v.tag_id: v for v in self.lab.vessels.values() if v.tag_id is not None}
        self._tag_sizes = {tag: v.tag_size_m for tag, v in self._by_tag.items()}
        self._T_tag_vessel = {tag: np.linalg.inv(tag_pose_in_vessel(v)) for tag, v in self._by_tag.items()}

    def add_image(
        self, rgb: np.ndarray, K: np.ndarray, dist: np.ndarray | None, T_world_camera: np.ndarray, stamp: float = 0.0
    ) -> list[TagDetection]:
        """Detect the lab's tags in one image taken from ``T_world_camera``; returns the detections used."""
        used = []
        for det in detect_tags(rgb, K, dist, tag_sizes=self._tag_sizes):
            if det.reprojection_error_px > self.max_reprojection_px:
                continue
            vessel = self._by_tag[det.tag_id]
            T_tag_vessel = self._T_tag_vessel[det.tag_id]
            # of the candidate poses, the one that leaves the vessel most nearly upright
            seen = max(
                (T_world_camera @ T_c for T_c, _ in det.candidates or [(det.T_camera_tag, 0.0)]),
                key=lambda T_tag: (T_tag @ T_tag_vessel)[2, 2],
            )
            raw = seen @ T_tag_vessel
            T = _upright_about_tag(raw, T_tag_vessel)
            self.observations.setdefault(vessel.id, []).append(
                Observation(
                    vessel.id,
                    T,
                    det.distance_m,
                    det.reprojection_error_px,
                    stamp,
                    math.acos(np.clip(raw[2, 2], -1, 1)),
                    seen,
                )
            )
            used.append(det)
        return used

    def forget(self, vessel_id: str) -> None:
        """Drop what was seen of a vessel (it was moved: only new views count)."""
        self.observations.pop(vessel_id, None)

    def estimate(self, vessel_id: str) -> VesselEstimate | None:
        obs = self.observations.get(vessel_id, [])
        if not obs:
            return None
        positions = np.array([o.T_world_vessel[:3, 3] for o in obs])
        median = np.median(positions, axis=0)
        keep = np.linalg.norm(positions - median, axis=1) <= self.outlier_m
        if not keep.any():
            keep = np.linalg.norm(positions - median, axis=1) == np.min(np.linalg.norm(positions - median, axis=1))
        kept = [o for o, k in zip(obs, keep) if k]
        weights = np.array([1.0 / max(o.distance_m, 0.05) ** 2 for o in kept])
        weights /= weights.sum()
        position = weights @ positions[keep]
        yaws = np.array([math.atan2(o.T_world_vessel[1, 0], o.T_world_vessel[0, 0]) for o in kept])
        yaw = math.atan2(weights @ np.sin(yaws), weights @ np.cos(yaws))
        tilts = [o.tilt_rad for o in kept]
        spread = float(np.sqrt(np.mean(np.sum((positions[keep] - position) ** 2, axis=1))))
        return VesselEstimate(
            vessel_id, pose_matrix(position, yaw), len(kept), int((~keep).sum()), spread, float(np.mean(tilts))
        )

    def estimates(self) -> dict[str, VesselEstimate]:
        return {vid: est for vid in self.observations if (est := self.estimate(vid)) is not None}

    def missing(self, vessel_ids) -> list[str]:
        """The vessels among ``vessel_ids`` that no view has seen."""
        return [vid for vid in vessel_ids if not self.observations.get(vid)]
