"""The run's belief about the scene: where each vessel is believed to stand, and what the hand holds.

One typed object on the blackboard (default key :data:`SCENE_KEY`, a skill's ``scene``
port) replaces the side channels skills used to share (``context.options["vessel_poses"]``,
``context.options["held_in_tcp"]``, ``context.scene``). Every belief carries when it was
formed (on the run's clock) and where it came from, so a grasp can tell a pose the camera
saw a second ago from the layout's nominal one:

- ``"layout"``: the lab layout's nominal pose (what is believed before anything is seen);
- ``"perception"``: the camera saw it (the look-around, a look before a grasp);
- ``"placed"``: the robot set it down there (the planned spot, turned as the hand turned it);
- ``"grasp"``: where the hand holds a vessel, from where it was believed to stand at the grasp.

Perception and the skills that move vessels write it; every skill that needs it declares
the ``scene`` port (``Port(SCENE_KEY, SceneBelief)``) and reads it with
``self.get("scene")``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import py_trees

from chembt.bt.skill import SCENE_KEY, Port

SOURCES = ("layout", "perception", "placed", "grasp")


def _pose(value) -> np.ndarray:
    pose = np.array(value, dtype=float)
    if pose.shape == (16,):
        pose = pose.reshape(4, 4)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(f"a belief's pose is a finite 4x4 transform, got shape {pose.shape}")
    return pose


def _source(source: str) -> str:
    if source not in SOURCES:
        raise ValueError(f"unknown belief source {source!r} (sources: {', '.join(SOURCES)})")
    return source


@dataclass(frozen=True)
class PoseBelief:
    """Where one vessel is believed to stand (4x4, bottom centre in the world), since when, and why."""

    pose: np.ndarray
    time_s: float
    source: str


@dataclass(frozen=True)
class HeldBelief:
    """What the hand holds: the vessel and its pose in the TCP frame, since when, and why."""

    vessel: str
    in_tcp: np.ndarray
    time_s: float
    source: str


@dataclass
class SceneBelief:
    """The vessels' believed poses and the hand's content; see the module docstring."""

    vessels: dict[str, PoseBelief] = field(default_factory=dict)
    held: HeldBelief | None = None

    @classmethod
    def from_lab(cls, lab, time_s: float = 0.0) -> SceneBelief:
        """Every vessel of ``lab`` at its layout pose (source "layout")."""
        belief = cls()
        if lab is not None:
            for vid, vessel in lab.vessels.items():
                belief.believe(vid, vessel.pose, time_s, "layout")
        return belief

    # -- vessels --------------------------------------------------------------------
    def believe(self, vessel: str, pose, time_s: float, source: str) -> PoseBelief:
        """Record that ``vessel`` stands at ``pose`` (seen, placed, ...) at ``time_s``."""
        belief = PoseBelief(_pose(pose), float(time_s), _source(source))
        self.vessels[vessel] = belief
        return belief

    def belief(self, vessel: str) -> PoseBelief | None:
        return self.vessels.get(vessel)

    def pose(self, vessel: str) -> np.ndarray | None:
        """The believed pose of ``vessel`` (a copy), or None when nothing is believed."""
        found = self.vessels.get(vessel)
        return None if found is None else found.pose.copy()

    def source(self, vessel: str) -> str | None:
        found = self.vessels.get(vessel)
        return None if found is None else found.source

    # -- the hand -------------------------------------------------------------------
    def hold(self, vessel: str, in_tcp, time_s: float, source: str = "grasp") -> HeldBelief:
        """The hand closed on ``vessel``, which sits at ``in_tcp`` in the TCP frame."""
        self.held = HeldBelief(vessel, _pose(in_tcp), float(time_s), _source(source))
        return self.held

    def holding(self, vessel: str | None = None) -> HeldBelief | None:
        """What the hand is believed to hold (only if it is ``vessel``, when given)."""
        if self.held is None or (vessel is not None and self.held.vessel != vessel):
            return None
        return self.held

    def release(self, vessel: str | None = None) -> HeldBelief | None:
        """The hand opened: forget what it held (returned), if it was ``vessel`` when given."""
        held = self.holding(vessel)
        if held is not None:
            self.held = None
        return held

    def to_json(self) -> dict:
        """For the record: positions rounded to 0.1 mm, with time and source."""
        out: dict = {
            "vessels": {
                vid: {"xyz": b.pose[:3, 3].round(4).tolist(), "time_s": round(b.time_s, 3), "source": b.source}
                for vid, b in self.vessels.items()
            }
        }
        if self.held is not None:
            out["held"] = {"vessel": self.held.vessel, "time_s": round(self.held.time_s, 3), "source": self.held.source}
        return out


SCENE_PORT = Port(SCENE_KEY, SceneBelief, "the scene as the run believes it (vessel poses, what the hand holds)")
"""The port a skill declares to read or write the belief: ``inputs={"scene": SCENE_PORT}``
(and in ``outputs`` too when it changes it: a pick, a place, a look)."""


def current(key: str = SCENE_KEY) -> SceneBelief | None:
    """The belief on the blackboard at ``key`` (for code that is not a skill: a device look-up, a test)."""
    value = py_trees.blackboard.Blackboard.storage.get(key)
    return value if isinstance(value, SceneBelief) else None


def install(belief: SceneBelief, key: str = SCENE_KEY) -> SceneBelief:
    """Put ``belief`` on the blackboard at ``key`` (the executive does this at every run's start)."""
    py_trees.blackboard.Blackboard.storage[key] = belief
    return belief
