"""What a 3-D view needs from a run, kept in the record and rebuilt from it.

:class:`StateSampler` rides along every run as a view (``update(executive)`` after each
tick) and writes, on the run's clock:

- a ``tree`` event with the tree's shape at the start and whenever it changes (chembt.bt.record);
- one ``scene`` event at the start: the bench (table, devices, vessels with their sizes and
  layout contents, the camera's mount) and the robot's name, so a replay needs only the record;
- ``state`` events at most every ``period_s`` (10 Hz) while something moves: ``q`` (the
  arm's joints from ``backend.arm.joint_state()``, 0.1 mrad), ``w`` (the gripper's
  opening) and ``vessels`` (``{id: [x, y, z, qw, qx, qy, qz]}``) for the vessels whose
  believed pose changed. Poses are the executive's belief (chembt.bt.belief), never the
  simulator's truth; a held vessel is where the hand holds it (forward kinematics and the
  belief's held-in-hand transform). Nothing is written while nothing changes (a stir, a
  wait), so a replay holds the last state across such a gap;
- a ``path`` event when a skill starts following a new trajectory: the TCP's planned path.

:class:`SceneState` is the reducer both the live view and the replay use: feed it events in
order (``apply``) and it knows the joints, the vessels' poses and contents' levels (the
layout's contents moved by each ``pour_done`` as the scale read it), the planned path, the
running skill with its feedback and progress, and the last fault.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import py_trees

from chembt.bt.belief import SCENE_KEY, SceneBelief
from chembt.chemistry import substance
from chembt.errors import InputError

PERIOD_S = 0.1  # 10 Hz on the run's clock
JOINT_STEP_RAD = 2e-4  # a joint change below this is not a new state
POSE_STEP = 5e-4
PATH_POINTS = 48


def quaternion(R) -> tuple[float, float, float, float]:
    """A rotation matrix's unit quaternion (w, x, y, z), w >= 0 (Shepperd's method: the largest
    diagonal term first, so it is exact near every angle; scipy's Rotation costs 100 times more,
    and the sampler turns a held vessel's pose into one ten times a second)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(R, dtype=float).tolist()
    trace = m00 + m11 + m22
    if trace > max(m00, m11, m22):
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1e-12, 1.0 + m00 - m11 - m22))
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1e-12, 1.0 + m11 - m00 - m22))
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(max(1e-12, 1.0 + m22 - m00 - m11))
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    norm = math.sqrt(sum(v * v for v in q)) * (1.0 if q[0] >= 0 else -1.0)
    return (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)


def pose7(T: np.ndarray) -> list[float]:
    """A 4x4 pose as [x, y, z, qw, qx, qy, qz] (viser's quaternion order), rounded for the record."""
    return [round(float(v), 4) for v in (*np.asarray(T)[:3, 3], *quaternion(np.asarray(T)[:3, :3]))]


def matrix(p7) -> np.ndarray:
    """[x, y, z, qw, qx, qy, qz] back to a 4x4 pose."""
    w, x, y, z = (float(v) for v in p7[3:7])
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = [float(v) for v in p7[:3]]
    return T


def scene_json(lab, robot_name: str) -> dict:
    """The bench as a ``scene`` event holds it (layout values only: what the run was told)."""
    cam = lab.camera
    return {
        "lab": lab.name,
        "lab_path": str(lab.path),
        "robot": robot_name,
        "base": pose7(lab.robot.base),
        "table": {
            "size_m": list(lab.table.size_m),
            "center_xy": list(lab.table.center_xy),
            "thickness_m": lab.table.thickness_m,
        },
        "devices": {
            d.id: {"pose": pose7(d.pose), "size_m": list(d.size_m), "model": d.model} for d in lab.devices.values()
        },
        "vessels": {
            v.id: {
                "kind": v.kind,
                "radius_m": v.radius_m,
                "height_m": v.height_m,
                "capacity_ml": v.capacity_ml,
                "pose": pose7(v.pose),
                "liquids": dict(v.contents.liquids),
                "solids": dict(v.contents.solids),
            }
            for v in lab.vessels.values()
        },
        "camera": {
            "link": cam.link,
            "T_link_camera": pose7(cam.T_link_camera),
            "width": cam.width,
            "height": cam.height,
            "fov_y_rad": 2.0 * math.atan(cam.height / (2.0 * cam.fy)),
        },
    }


def held_pose(robot, base: np.ndarray, q, in_tcp: np.ndarray) -> np.ndarray:
    """Where a held vessel stands: the base, the TCP by forward kinematics, the held-in-hand transform."""
    return base @ robot.fk(np.asarray(q)[: robot.dof], "tcp") @ in_tcp


def _moved(a: np.ndarray, b: np.ndarray | None) -> bool:
    """Moved by more than POSE_STEP (0.5 mm along an axis, or a rotation element by 5e-4: about 0.5 mrad)."""
    return b is None or float(np.max(np.abs(a[:3] - b[:3]))) > POSE_STEP


class StateSampler:
    """Writes the ``scene``, ``state`` and ``path`` events of a run (see the module docstring)."""

    def __init__(self, record, backend, robot, lab, robot_name: str | None = None, period_s: float = PERIOD_S):
        self.record = record
        self.arm = backend.arm
        self.gripper = getattr(backend, "gripper", None)
        self.robot = robot
        self.lab = lab
        self.robot_name = robot_name or getattr(robot, "name", lab.robot.model)
        self.base = np.asarray(lab.robot.base, dtype=float)
        self.period_s = float(period_s)
        self._next_t = -math.inf
        self._q: np.ndarray | None = None
        self._w: float | None = None
        self._poses: dict[str, np.ndarray] = {}
        self._beliefs: dict = {}
        self._paths: dict[str, int] = {}
        self._started = False
        self._shape: tuple = ()

    def start(self) -> None:
        if not self._started:
            self._started = True
            self.record.event("scene", **scene_json(self.lab, self.robot_name))

    def on_status(self, node, t: float) -> None:
        pass

    def update(self, executive) -> None:
        self.start()
        t = executive.clock.now()
        if t + 1e-9 < self._next_t:
            return
        self._next_t = t + self.period_s
        self._note_tree(getattr(executive, "root", None))
        self.sample(executive)

    def _note_tree(self, root) -> None:
        """A ``tree`` event whenever the tree's shape changed (a plan node adds the steps it planned)."""
        if root is None:
            return
        shape = tuple(id(n) for n in root.iterate())
        if shape != self._shape:
            self._shape = shape
            self.record.write_tree(root)

    def sample(self, executive=None) -> dict | None:
        """One ``state`` event with what changed since the last (None when nothing did)."""
        q = np.asarray(self.arm.joint_state().positions, dtype=float)
        fields: dict = {}
        if self._q is None or np.max(np.abs(q - self._q)) > JOINT_STEP_RAD:
            self._q = q
            fields["q"] = [round(float(v), 4) for v in q]
        width = getattr(self.gripper, "width", None)
        if callable(width):
            w = round(float(width()), 4)
            if w != self._w:
                self._w = w
                fields["w"] = w
        moved = self._moved_vessels(q)
        if moved:
            fields["vessels"] = moved
        if executive is not None:
            self._note_paths(executive)
        if fields:
            self.record.event("state", **fields)
            return fields
        return None

    def _moved_vessels(self, q) -> dict[str, list[float]]:
        """The believed poses that changed, the held vessel carried by the hand (forward kinematics and the
        belief's held-in-hand transform); a vessel whose belief is the same object as last time is skipped."""
        belief = py_trees.blackboard.Blackboard.storage.get(SCENE_KEY)
        if not isinstance(belief, SceneBelief):
            return {}
        held = belief.held.vessel if belief.held is not None else None
        moved = {}
        for vid in {*belief.vessels, *([held] if held else [])}:
            found = belief.vessels.get(vid)
            if vid != held and self._beliefs.get(vid) is found:
                continue
            self._beliefs[vid] = found
            T = held_pose(self.robot, self.base, q, belief.held.in_tcp) if vid == held else found.pose
            if _moved(T, self._poses.get(vid)):
                self._poses[vid] = T
                moved[vid] = pose7(T)
        return moved

    def _note_paths(self, executive) -> None:
        for skill in executive.running_skills():
            follower = getattr(skill, "follower", None)
            trajectory = getattr(follower, "trajectory", None)
            if trajectory is None or self._paths.get(skill.name) == id(trajectory):
                continue
            self._paths[skill.name] = id(trajectory)
            self.record.event(
                "path",
                node=skill.name,
                tcp=self.tcp_path(trajectory.positions),
                duration_s=round(float(trajectory.duration), 3),
            )

    def tcp_path(self, positions) -> list[list[float]]:
        positions = np.asarray(positions, dtype=float)
        idx = np.unique(np.linspace(0, len(positions) - 1, min(PATH_POINTS, len(positions))).round().astype(int))
        return [
            [round(float(v), 4) for v in (self.base @ self.robot.fk(positions[i][: self.robot.dof], "tcp"))[:3, 3]]
            for i in idx
        ]

    def close(self, outcome) -> None:
        pass


def _amounts(vessel: dict) -> tuple[float, float]:
    """(liquid mL, solid bulk mL) of a vessel's contents."""
    liquid = sum(float(v) for v in vessel.get("liquids", {}).values())
    solid = 0.0
    for name, grams in vessel.get("solids", {}).items():
        try:
            s = substance(name)
            density = s.bulk_density_g_per_ml or s.density_g_per_ml
        except InputError:
            density = 1.0
        solid += float(grams) / density
    return liquid, solid


class SceneState:
    """The scene as known at some time of a run, from its events in order (see the module docstring)."""

    def __init__(self):
        self.t = 0.0
        self.scene: dict | None = None
        self.q: list[float] | None = None
        self.width: float | None = None
        self.poses: dict[str, list[float]] = {}
        self.contents: dict[str, dict] = {}
        self.path: list[list[float]] = []
        self.path_node: str | None = None
        self.skill: str | None = None
        self.skill_id: str | None = None
        self.feedback: str = ""
        self.progress: tuple | None = None
        self.step: str | None = None
        self.fault: str | None = None
        self.outcome: str | None = None
        self._goals: set[str] = set()

    def apply(self, e: dict) -> None:
        self.t = float(e.get("t", self.t))
        kind = e.get("kind")
        if kind == "scene":
            self.scene = e
            for vid, v in e.get("vessels", {}).items():
                self.poses.setdefault(vid, v["pose"])
                self.contents[vid] = {"liquids": dict(v.get("liquids", {})), "solids": dict(v.get("solids", {}))}
        elif kind == "tree":
            nodes = e.get("nodes", [])
            root = next((n["id"] for n in nodes if n.get("parent") is None), None)
            self._goals = {n["id"] for n in nodes if n.get("parent") == root and root is not None}
        elif kind == "state":
            if "q" in e:
                self.q = e["q"]
            if "w" in e:
                self.width = e["w"]
            self.poses.update(e.get("vessels", {}))
        elif kind == "path":
            self.path, self.path_node = e.get("tcp", []), e.get("node")
        elif kind == "status":
            self._status(e)
        elif kind == "progress" and e.get("node") == self.skill:
            self.progress = (e.get("done"), e.get("total"), e.get("unit"))
        elif kind == "pour_done":
            self._pour(e)
        elif kind == "fault":
            self.fault = e.get("reason")
        elif kind == "run_end":
            self.outcome = e.get("outcome")

    def _status(self, e: dict) -> None:
        if e.get("id") in self._goals and e.get("status") == "RUNNING":
            self.step = e.get("node")
        if not e.get("skill"):
            return
        if e.get("status") == "RUNNING":
            if e.get("id") != self.skill_id:
                self.progress = None
            self.skill, self.skill_id, self.feedback = e.get("node"), e.get("id"), e.get("message", "")
        elif e.get("id") == self.skill_id:
            self.feedback = f"{e.get('status', '').lower()}: {e.get('message', '')}".rstrip(": ")

    def _pour(self, e: dict) -> None:
        grams = float(e.get("reading_g") or 0.0)
        reagent = e.get("reagent") or "?"
        try:
            s = substance(reagent)
            liquid, density = s.phase == "liquid", s.density_g_per_ml
        except InputError:
            liquid, density = True, 1.0
        for vid, sign in ((e.get("vessel"), -1.0), (e.get("target"), 1.0)):
            if vid not in self.contents:
                continue
            box = self.contents[vid]["liquids" if liquid else "solids"]
            key = next((k for k in box if _same(k, reagent)), reagent)
            amount = grams / density if liquid else grams
            box[key] = max(0.0, float(box.get(key, 0.0)) + sign * amount)

    def level(self, vessel_id: str) -> tuple[float, float]:
        """(liquid height, solid height) in metres above the vessel's bottom, as believed."""
        v = (self.scene or {}).get("vessels", {}).get(vessel_id)
        if v is None or vessel_id not in self.contents:
            return 0.0, 0.0
        liquid_ml, solid_ml = _amounts(self.contents[vessel_id])
        area = math.pi * float(v["radius_m"]) ** 2
        solid_h = min(float(v["height_m"]), solid_ml * 1e-6 / area)
        total_h = min(float(v["height_m"]), (liquid_ml + solid_ml) * 1e-6 / area)
        return total_h, solid_h


def _same(a: str, b: str) -> bool:
    try:
        return substance(a).name == substance(b).name
    except InputError:
        return a.strip().lower() == b.strip().lower()


class Replay:
    """A record's events, to be asked what the scene was at any time (``at(t)``).

    Joints are interpolated between samples closer than two periods; across a longer gap
    (nothing moved) the earlier sample holds.
    """

    def __init__(self, events: list[dict], directory: str | Path | None = None):
        self.events = events
        self.directory = Path(directory) if directory is not None else None
        if not any(e.get("kind") == "scene" for e in events):
            where = f"{self.directory / 'events.jsonl'}" if self.directory else "the record"
            raise InputError(f"{where}: no scene event (a record from before 3-D replay was kept); nothing to show")
        self.start = float(
            next(e for e in events if e.get("kind") == "scene").get("t", 0.0)
        )  # where there is a scene to show
        self.end = float(events[-1].get("t", 0.0)) if events else 0.0
        self._times = np.array([float(e.get("t", 0.0)) for e in events])
        self._q = [
            (float(e["t"]), np.asarray(e["q"], dtype=float)) for e in events if e.get("kind") == "state" and "q" in e
        ]
        self._images = _images(self.directory / "images") if self.directory else []

    def at(self, t: float) -> SceneState:
        state = SceneState()
        n = int(np.searchsorted(self._times, t, side="right"))
        for e in self.events[:n]:
            state.apply(e)
        state.t = float(t)
        q = self.joints_at(t)
        if q is not None:
            state.q = q.tolist()
        return state

    def joints_at(self, t: float) -> np.ndarray | None:
        if not self._q:
            return None
        times = [s[0] for s in self._q]
        i = int(np.searchsorted(times, t, side="right")) - 1
        if i < 0:
            return self._q[0][1]
        if i + 1 >= len(self._q):
            return self._q[i][1]
        (t0, q0), (t1, q1) = self._q[i], self._q[i + 1]
        if t1 - t0 > 2 * PERIOD_S + 1e-9:
            return q0
        return q0 + (q1 - q0) * (t - t0) / (t1 - t0)

    def image_at(self, t: float) -> Path | None:
        """The last camera image saved in the record's images/ folder at or before ``t``."""
        found = None
        for stamp, path in self._images:
            if stamp > t:
                break
            found = path
        return found


_STAMP = re.compile(r"_(\d+(?:\.\d+)?)(?:_\d+)?\.png$")


def _images(folder: Path) -> list[tuple[float, Path]]:
    """The images a skill saved (``name_<time>_<k>.png``), by time."""
    if not folder.is_dir():
        return []
    found = []
    for path in folder.glob("*.png"):
        match = _STAMP.search(path.name)
        if match:
            found.append((float(match.group(1)), path))
    return sorted(found)
