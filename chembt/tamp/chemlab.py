"""The chemlab domain's samplers: grasps, placements, IK, pour and view poses, motions, collisions.

Each sampler is the real thing: IK with pinocchio (``chembt.robots``), collision checks
with python-fcl (``chembt.collision``), motions with OMPL timed by Ruckig
(``chembt.motion``). They are bound by name to the declarations in
``domains/chemlab/streams.pddl``.

Collisions are split the way PDDLStream's examples split them. A motion is planned in
the scene as it stands when the goal is planned (every vessel where it is); if that
fails, a second sample is planned against the fixed scene only (table, devices and the
vessels that never move). Whether a trajectory clears one movable vessel at one pose is
a separate test stream (``test-cfree-traj``), so the task planner can see that a beaker
is in the way, and move it first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from chembt.motion.trajectory import Trajectory
from chembt.tamp.streams import StreamFailure

APPROACH_M = 0.10  # pre-grasp stand-off along the approach
MIN_GRASP_HEIGHT_M = 0.04  # the hand's lower edge stays above the vessel's support
HAND_HALF_WIDTH_M = 0.11  # the Franka Hand is 0.2 m across the fingers' closing direction
HAND_CLEARANCE_M = 0.06  # free space kept around a vessel when another is set down
APPROACH_CORRIDOR_M = 0.22  # how far in front of a vessel (towards the robot) its approach reaches
LIFT_M = 0.04  # lift after closing, before a carried move
POUR_CLEARANCE_M = 0.04  # the held vessel's bottom above the target's rim
VIEW_HEIGHT_M = 0.32  # camera above the observed vessel's rim
TOLERANCE_RAD = 0.1  # the paper's upright tolerance while carrying
POUR_ROOM_RAD = 1.6  # the pouring joint needs this much travel on one side
MOTION_BUDGET_S = 1.5
SPARE_IK_SOLUTIONS = 3  # side-grasp IK solutions sought beyond those wanted where some are off the robot's branch
YAW_OFFSETS = (0.0, 0.35, -0.35, 0.7, -0.7)
PLACEMENT_AREA = ((0.22, 0.72), (-0.45, 0.45))  # x, y on the table a beaker may be put (reachable)
PLACEMENT_REACH_M = (0.30, 0.72)  # distance from the robot's base a beaker may be put at
PLACEMENT_STEP_M = 0.03
PLACEMENT_BAND_M = 0.25  # spots are offered nearest band first, shuffled within a band
DEVICE_PLACEMENT_STEP_M = 0.02  # a device's top is small: a finer grid
DEVICE_EDGE_M = 0.005  # a vessel set on a device's top stands this far inside its edge
DEVICE_CLEARANCE_M = 0.025  # gap kept to vessels on the same top (the hand's clearance is checked by IK)
STREAM_COSTS = {
    "sample-grasp": 0.1, "sample-placement": 0.1, "sample-placement-on": 0.1, "test-cfree-pose": 0.05, "sample-view": 0.5,
    "inverse-kinematics": 0.5, "sample-pour": 0.5, "test-cfree-traj": 0.2,
    "plan-free-motion": 5.0, "plan-holding-motion": 6.0,
}
PREFIXES = {
    "sample-grasp": "g", "sample-placement": "p", "sample-placement-on": "p", "inverse-kinematics": "q", "sample-pour": "q",
    "sample-view": "q", "plan-free-motion": "t", "plan-holding-motion": "t",
}


# ------------------------------------------------------------------ values the streams make


@dataclass(eq=False)
class Pose:
    vessel: str
    T: np.ndarray  # the vessel's bottom centre in the world

    def to_json(self):
        return np.round(self.T, 6).tolist()


@dataclass(eq=False)
class Grasp:
    vessel: str
    side: object  # chembt.robots.SideGrasp

    def to_json(self):
        return {"height_m": round(self.side.height_m, 4), "T_tcp_grasped": np.round(self.side.T_tcp_grasped, 6).tolist()}


@dataclass(eq=False)
class Conf:
    q: np.ndarray
    label: str = ""

    def to_json(self):
        return np.round(self.q, 6).tolist()


@dataclass(eq=False)
class PickPath:
    """Approach from the pre-grasp, close, lift: what pick follows and place reverses."""

    vessel: str
    grasp: Grasp
    q_pre: np.ndarray
    q_grasp: np.ndarray
    q_lift: np.ndarray
    approach: Trajectory
    lift: Trajectory
    T_world_tcp: np.ndarray
    check_states: list = field(default_factory=list)  # (q, holding?) pairs for the collision tests
    clear: bool = True  # misses every other vessel where it stands now
    blockers: frozenset = frozenset()  # when not clear: the vessels in the way


@dataclass(eq=False)
class Motion:
    trajectory: Trajectory
    holding: str | None
    grasp: Grasp | None
    constrained: bool
    check_states: np.ndarray | None = None


@dataclass
class Scene:
    """Where things are between goals (algorithm 1's scene representation)."""

    poses: dict[str, np.ndarray]  # vessel id -> bottom-centre pose
    q: np.ndarray  # the arm's configuration
    liquids: dict[str, dict[str, float]]  # vessel id -> substance -> mL
    solids: dict[str, dict[str, float]]  # vessel id -> substance -> g

    @classmethod
    def from_lab(cls, lab, q: np.ndarray, poses: dict[str, np.ndarray] | None = None) -> "Scene":
        """The layout's scene; ``poses`` (e.g. perceived ones) override the nominal poses."""
        chosen = {vid: np.array(v.pose, dtype=float) for vid, v in lab.vessels.items()}
        for vid, T in (poses or {}).items():
            chosen[vid] = np.asarray(T, dtype=float)
        return cls(chosen, np.asarray(q, dtype=float),
                   {vid: dict(v.contents.liquids) for vid, v in lab.vessels.items()},
                   {vid: dict(v.contents.solids) for vid, v in lab.vessels.items()})

    def filled(self, vessel_id: str) -> bool:
        return any(v > 0 for v in self.liquids[vessel_id].values()) or any(v > 0 for v in self.solids[vessel_id].values())

    def liquid(self, vessel_id: str) -> bool:
        return any(v > 0 for v in self.liquids[vessel_id].values())


# ------------------------------------------------------------------ geometry helpers


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _frame(origin, yaw: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _rot_z(yaw)
    T[:3, 3] = origin
    return T


def _check_subset(path: np.ndarray, max_step: float = 0.03) -> np.ndarray:
    """States of a dense path no more than ``max_step`` rad apart (the ends always kept)."""
    path = np.asarray(path)
    if len(path) <= 2:
        return path
    # a timed trajectory is sampled at 1 kHz: thin it first (10 ms moves well under max_step)
    stride = max(1, len(path) // 2000)
    thin = np.vstack([path[::stride], path[-1:]])
    keep = [0]
    last = thin[0]
    for i in range(1, len(thin)):
        if np.abs(thin[i] - last).max() >= max_step:
            keep.append(i)
            last = thin[i]
    if keep[-1] != len(thin) - 1:
        keep.append(len(thin) - 1)
    return thin[keep]


def reversed_trajectory(traj: Trajectory) -> Trajectory:
    """The same path run backwards: positions reversed, velocities negated."""
    return Trajectory(traj.joint_names, traj.dt, traj.positions[::-1].copy(), -traj.velocities[::-1].copy(),
                      dict(traj.meta, reversed=not traj.meta.get("reversed", False)))


def _backwards(motion: Motion) -> Motion:
    return Motion(reversed_trajectory(motion.trajectory), motion.holding, motion.grasp, motion.constrained,
                  None if motion.check_states is None else motion.check_states[::-1].copy())


def _put(world, vessel, T_bottom: np.ndarray) -> None:
    """(Re)place a vessel's cylinder in a collision world, standing on ``T_bottom``."""
    if vessel.id in world.names:
        world.remove(vessel.id)
    world.add_vessel(vessel, T_bottom)


def _line(q_from: np.ndarray, q_to: np.ndarray, max_step: float = 0.01) -> np.ndarray:
    n = max(2, int(np.ceil(np.max(np.abs(q_to - q_from)) / max_step)) + 1)
    return np.linspace(q_from, q_to, n)


# ------------------------------------------------------------------ the samplers


class ChemlabStreams:
    """Samplers for one robot in one lab; ``scene`` says where every vessel is now."""

    def __init__(self, robot, lab, scene, rng=None, motion_budget_s: float = MOTION_BUDGET_S):
        from chembt.collision import CollisionWorld
        from chembt.motion.planner import MotionPlanner

        self.robot = robot
        self.lab = lab
        self.scene = scene
        self.rng = np.random.default_rng(rng)
        self.motion_budget_s = motion_budget_s
        self.movable = {vid for vid, v in lab.vessels.items() if v.max_carry_ml > 0}
        # the fixed scene: table, devices, vessels that never move
        self.static_world = CollisionWorld.from_lab(robot, lab)
        # the scene as it stands: the fixed scene and every movable vessel where it is
        self.scene_world = CollisionWorld.from_lab(robot, lab)
        for vid in lab.vessels:
            if vid in self.movable:
                self.static_world.remove(vid)
            else:
                _put(self.static_world, lab.vessels[vid], scene.poses[vid])
            _put(self.scene_world, lab.vessels[vid], scene.poses[vid])
        self.static_planner = MotionPlanner(robot, self.static_world, rng=int(self.rng.integers(1 << 30)), planner="rrtconnect")
        self.scene_planner = MotionPlanner(robot, self.scene_world, rng=int(self.rng.integers(1 << 30)), planner="rrtconnect")
        # one world per movable vessel, holding only it: the collision tests
        self.probe_worlds = {}
        for vid in self.movable:
            world = CollisionWorld(robot)
            world.add_vessel(lab.vessels[vid])
            self.probe_worlds[vid] = world
        self.stats = {"motion_plans": 0, "motion_time_s": 0.0}
        self.blockers: set[str] = set()  # movable vessels some trajectory was found to hit
        self.keep_clear: set[str] = set()  # vessels whose reach placements must stay out of
        self._motions: dict[tuple, list] = {}  # (id q1, id q2, id grasp) -> motions planned

    def scene_updated(self) -> None:
        """Move the scene world's vessels to where the scene now says they are."""
        for vid in self.movable:
            _put(self.scene_world, self.lab.vessels[vid], self.scene.poses[vid])
        self.scene_planner.scene_changed()

    def samplers(self) -> dict:
        return {
            "sample-grasp": self.sample_grasp,
            "sample-placement": self.sample_placement,
            "sample-placement-on": self.sample_placement,
            "inverse-kinematics": self.inverse_kinematics,
            "sample-pour": self.sample_pour,
            "sample-view": self.sample_view,
            "plan-free-motion": self.plan_free_motion,
            "plan-holding-motion": self.plan_holding_motion,
            "test-cfree-traj": self.test_cfree_traj,
            "test-cfree-pose": self.test_cfree_pose,
        }

    # -- grasps and placements ----------------------------------------------------------

    def sample_grasp(self, vessel_id: str):
        """Side grasps, lowest first: about half the vessel's height, the hand clear of its support."""
        from chembt.robots import side_grasp

        vessel = self.lab.vessels[vessel_id]
        made = False
        heights = []
        for fraction in (0.5, 0.7):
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

    def sample_placement(self, vessel_id: str, surface: str):
        """Free spots on the table within reach, clear of devices and of vessels where they stand
        now, from which the vessel can be picked up again; spots on a 3 cm grid, the nearest first
        (a short carry), in random order within each band.
        ``surface`` a device id: spots on that device's top (see :meth:`_device_placements`)."""
        if surface in self.lab.devices:
            yield from self._device_placements(vessel_id, self.lab.devices[surface])
            return
        vessel = self.lab.vessels[vessel_id]
        (x0, x1), (y0, y1) = PLACEMENT_AREA
        table = self.lab.table
        tx0, tx1 = table.center_xy[0] - table.size_m[0] / 2, table.center_xy[0] + table.size_m[0] / 2
        ty0, ty1 = table.center_xy[1] - table.size_m[1] / 2, table.center_xy[1] + table.size_m[1] / 2
        r = vessel.radius_m + 0.02
        spots = [(x, y) for x in np.arange(x0, x1 + 1e-9, PLACEMENT_STEP_M) for y in np.arange(y0, y1 + 1e-9, PLACEMENT_STEP_M)
                 if tx0 + r <= x <= tx1 - r and ty0 + r <= y <= ty1 - r
                 and PLACEMENT_REACH_M[0] <= math.hypot(x, y) <= PLACEMENT_REACH_M[1]
                 and not any(self._near_device(d, x, y, r) for d in self.lab.devices.values())]
        here = self.scene.poses[vessel_id][:2, 3]
        self.rng.shuffle(spots)
        spots.sort(key=lambda s: int(math.hypot(s[0] - here[0], s[1] - here[1]) / PLACEMENT_BAND_M))
        tried = 0
        for x, y in spots:
            if any(self._in_the_way(x, y, r, T[:3, 3], self.lab.vessels[o].radius_m, o in self.movable, o in self.keep_clear)
                   for o, T in self.scene.poses.items() if o != vessel_id):
                continue
            pose = Pose(vessel_id, _frame((float(x), float(y), 0.0), 0.0))
            tried += 1
            if self._graspable_at(vessel_id, pose):
                yield (pose,)
            elif tried % 4 == 0:
                yield StreamFailure(f"{vessel_id} could not be grasped at {tried} free spots tried")
        yield StreamFailure(f"no free spot on the {surface} for {vessel_id} ({tried} tried)")

    def _device_placements(self, vessel_id: str, device):
        """Spots on ``device``'s top (a beaker set on the balance to be weighed), the nearest first.

        The whole footprint stands on the top, clear of the vessels already there; the
        vessel can be picked up from the spot, and every movable vessel on the same top can
        still be picked up with it standing there (IK and collision checks, not the table's
        corridor rule: a balance's top is too small for that rule to leave any room).
        """
        vessel = self.lab.vessels[vessel_id]
        r = vessel.radius_m
        hx, hy = device.size_m[0] / 2 - r - DEVICE_EDGE_M, device.size_m[1] / 2 - r - DEVICE_EDGE_M
        if hx < 0 or hy < 0:
            yield StreamFailure(f"{vessel_id} (radius {r * 1000:.0f} mm) does not fit on the top of {device.id}")
            return
        top = device.top_height_m
        others = [(o, T) for o, T in self.scene.poses.items() if o != vessel_id]
        sharing = {o for o, T in others if self._stands_on(device, T)}
        spots = []
        for lx in np.arange(-hx, hx + 1e-9, DEVICE_PLACEMENT_STEP_M):
            for ly in np.arange(-hy, hy + 1e-9, DEVICE_PLACEMENT_STEP_M):
                x, y = (device.pose @ np.array([lx, ly, 0.0, 1.0]))[:2]
                if not PLACEMENT_REACH_M[0] <= math.hypot(x, y) <= PLACEMENT_REACH_M[1]:
                    continue
                room = min((math.hypot(x - T[0, 3], y - T[1, 3]) - r - self.lab.vessels[o].radius_m for o, T in others),
                           default=1.0)
                if room < DEVICE_CLEARANCE_M:
                    continue
                if any(self._in_the_way(x, y, r + 0.02, T[:3, 3], self.lab.vessels[o].radius_m, o in self.movable, o in self.keep_clear)
                       for o, T in others if o not in sharing):
                    continue
                spots.append((float(x), float(y)))
        # the nearest to where the vessel stands first (a short carry: panda7 found no upright carry to
        # the roomier spots beyond the water beaker, and gave up weighing the salt by difference)
        here = self.scene.poses[vessel_id][:2, 3]
        spots.sort(key=lambda s: math.hypot(s[0] - here[0], s[1] - here[1]))
        tried = 0
        for x, y in spots:
            pose = Pose(vessel_id, _frame((x, y, top), 0.0))
            tried += 1
            if self._graspable_at(vessel_id, pose) and all(self._still_graspable(o, vessel_id, pose) for o in sorted(sharing & self.movable)):
                yield (pose,)
            elif tried % 4 == 0:
                yield StreamFailure(f"{vessel_id}: no spot on the top of {device.id} that leaves it and its neighbours graspable "
                                    f"({tried} tried)")
        yield StreamFailure(f"no room on the top of {device.id} for {vessel_id} ({len(spots)} free spots, {tried} tried)")

    @staticmethod
    def _stands_on(device, T: np.ndarray) -> bool:
        local = np.linalg.inv(device.pose) @ np.array([T[0, 3], T[1, 3], 0.0, 1.0])
        return (abs(local[0]) <= device.size_m[0] / 2 and abs(local[1]) <= device.size_m[1] / 2
                and abs(T[2, 3] - device.top_height_m) < 0.01)

    def _still_graspable(self, other_id: str, vessel_id: str, pose: Pose) -> bool:
        """Whether ``other_id`` can still be picked up where it stands with ``vessel_id`` set down at ``pose``."""
        world = self.scene_world
        vessel = self.lab.vessels[vessel_id]
        _put(world, vessel, pose.T)
        try:
            return self._graspable_at(other_id, Pose(other_id, self.scene.poses[other_id]))
        finally:
            _put(world, vessel, self.scene.poses[vessel_id])

    def _graspable_at(self, vessel_id: str, pose: Pose) -> bool:
        """Some side grasp reaches the vessel there without meeting another vessel: a spot
        to put it down is worth offering only if it can be picked up from there again."""
        for item in self.sample_grasp(vessel_id):
            if isinstance(item, StreamFailure):
                continue
            for sample in self.inverse_kinematics(vessel_id, pose, item[0]):
                if not isinstance(sample, StreamFailure) and sample[2].clear:
                    return True
        return False

    @staticmethod
    def _in_the_way(x, y, r, other, other_r, movable: bool = True, wide: bool = False) -> bool:
        """Too close to another vessel, or in the corridor a hand takes to reach it from the
        robot's side (the hand is 0.2 m wide): a vessel set down there would block it."""
        if math.hypot(x - other[0], y - other[1]) < r + other_r + HAND_CLEARANCE_M:
            return True
        if not movable:
            return False
        reach = math.hypot(other[0], other[1])
        if reach < 1e-6:
            return False
        ux, uy = other[0] / reach, other[1] / reach
        along = (other[0] - x) * ux + (other[1] - y) * uy  # how far towards the robot from the vessel
        across = abs((x - other[0]) * uy - (y - other[1]) * ux)
        if wide:  # the vessel the way is being cleared to: keep the hand's and the wrist's way free
            if -0.05 <= along <= 0.18:
                return across < r + other_r + HAND_HALF_WIDTH_M
            return 0.18 < along <= 2 * APPROACH_CORRIDOR_M and across < r + 0.08
        return 0.0 <= along <= APPROACH_CORRIDOR_M and across < r + HAND_HALF_WIDTH_M * 0.7

    @staticmethod
    def _near_device(device, x, y, r) -> bool:
        local = np.linalg.inv(device.pose) @ np.array([x, y, 0.0, 1.0])
        return abs(local[0]) <= device.size_m[0] / 2 + r and abs(local[1]) <= device.size_m[1] / 2 + r

    # -- IK -----------------------------------------------------------------------------

    def _ik(self, T_world_tcp: np.ndarray, seed: np.ndarray, n: int = 1) -> list[np.ndarray]:
        return self.robot.ik(T_world_tcp, "tcp", q_seed=seed, n_solutions=n, objective="pose", rng=self.rng, timeout=0.05)

    def _side_grasp_ik(self, T_world_tcp: np.ndarray, n: int = 1) -> list[np.ndarray]:
        """Configurations holding a side grasp at ``T_world_tcp``, all on the robot's side-grasp
        branch (an upright carry cannot join two branches), nearest the branch's seed first."""
        robot = self.robot
        if not robot.side_grasp_branch_matters:
            return self._ik(T_world_tcp, robot.home, n)
        candidates = robot.ik(T_world_tcp, "tcp", q_seed=robot.side_grasp_seed(T_world_tcp), n_solutions=n + SPARE_IK_SOLUTIONS,
                              objective="pose", rng=self.rng, timeout=0.08)
        return [q for q in candidates if robot.on_side_grasp_branch(q)][:n]

    def _first_contact(self, states, world=None) -> str:
        """The first collision along ``states`` as 'a-b' text, or '' when they are all clear."""
        world = world or self.static_world
        for q in states:
            if not self.robot.within_limits(q):
                return "joint limits"
            if world.in_collision(q):
                return ", ".join("-".join(pair) for pair in world.contacts(q, first=True)) or "collision"
        return ""

    def _valid(self, q: np.ndarray, world=None) -> bool:
        world = world or self.static_world
        return bool(self.robot.within_limits(q)) and not world.in_collision(q)

    def inverse_kinematics(self, vessel_id: str, pose: Pose, grasp: Grasp):
        """Pre-grasp, grasp and lifted configurations for a side grasp, approaching from the robot's side."""
        vessel = self.lab.vessels[vessel_id]
        bottom = pose.T[:3, 3]
        base_yaw = math.atan2(bottom[1], bottom[0])
        T_tcp_grasped = grasp.side.T_tcp_grasped
        failures = []
        crowded = []
        for offset in YAW_OFFSETS:
            yaw = base_yaw + offset
            T_grasped = _frame(bottom + np.array([0.0, 0.0, grasp.side.height_m]), yaw)
            T_tcp = T_grasped @ np.linalg.inv(T_tcp_grasped)
            approach = T_tcp[:3, 2]
            grasps = self._side_grasp_ik(T_tcp, n=2)
            for q_grasp in grasps:
                T_pre = T_tcp.copy()
                T_pre[:3, 3] -= APPROACH_M * approach
                T_lift = T_tcp.copy()
                T_lift[2, 3] += LIFT_M
                pre = self._ik(T_pre, q_grasp)
                lift = self._ik(T_lift, q_grasp)
                if not pre or not lift:
                    failures.append("no IK for the pre-grasp or lift")
                    continue
                q_pre, q_lift = pre[0], lift[0]
                if np.max(np.abs(q_pre - q_grasp)) > 0.6 or np.max(np.abs(q_lift - q_grasp)) > 0.4:
                    failures.append("pre-grasp or lift flips the arm")
                    continue
                approach_path = _line(q_pre, q_grasp)
                lift_path = _line(q_grasp, q_lift)
                hit = self._first_contact(_check_subset(approach_path, 0.02))
                if hit:
                    failures.append(f"approach at yaw {math.degrees(yaw):.0f} deg collides ({hit})")
                    continue
                # the vessel leaves its support during the first centimetre of the lift:
                # check it clear of everything from there on
                airborne = lift_path[int(len(lift_path) * 0.4):]
                if not self._holding_clear(airborne, vessel, grasp):
                    failures.append(f"lift at yaw {math.degrees(yaw):.0f} deg collides with the fixed scene")
                    continue
                from chembt.motion.timing import time_path

                try:
                    approach_traj = time_path(self.robot, approach_path, meta={"kind": "approach", "vessel": vessel_id})
                    lift_traj = time_path(self.robot, lift_path, carrying_liquid=vessel.contents.liquid_ml > 0,
                                          meta={"kind": "lift", "vessel": vessel_id})
                except Exception as exc:  # TimingError: report, try the next candidate
                    failures.append(f"timing: {exc}")
                    continue
                checks = [(q, False) for q in _check_subset(approach_path)] + [(q, True) for q in _check_subset(airborne)]
                path = PickPath(vessel_id, grasp, q_pre, q_grasp, q_lift, approach_traj, lift_traj, T_tcp, checks)
                sample = (Conf(q_pre, f"pre-grasp {vessel_id}"), Conf(q_lift, f"lifted {vessel_id}"), path)
                path.clear = self._clear_of_scene(checks, vessel_id, grasp)
                if path.clear:
                    yield sample
                else:
                    crowded.append(sample)  # the hand meets another vessel: offered after the clear ones
            if not grasps:
                failures.append(f"no IK for the grasp at yaw {math.degrees(yaw):.0f} deg")
        # Of the approaches that run into vessels, offer one per set of vessels in the way
        # (fewest first): the task planner moves those, and more samples blocked by the
        # same vessels would only cost it planning rounds.
        offered = set()
        for blockers, sample in sorted(((self._blocked_by(c[2]), c) for c in crowded), key=lambda bc: len(bc[0])):
            if blockers not in offered:
                offered.add(blockers)
                sample[2].blockers = blockers
                yield sample
        yield StreamFailure(f"{vessel_id} at {np.round(bottom[:2], 3).tolist()}: " + (failures[-1] if failures else "no IK"))

    def obstruction(self, vessel_id: str) -> frozenset:
        """The vessels that stand in the way of every grasp of ``vessel_id`` now (the fewest
        found), or an empty set when some grasp reaches it. The planner moves these first:
        the paper's "reposition obstacles if necessary", as a goal of its own."""
        pose = Pose(vessel_id, self.scene.poses[vessel_id])
        best = None
        for item in self.sample_grasp(vessel_id):
            if isinstance(item, StreamFailure):
                continue
            for sample in self.inverse_kinematics(vessel_id, pose, item[0]):
                if isinstance(sample, StreamFailure):
                    continue
                path = sample[2]
                if path.clear:
                    return frozenset()
                if best is None or len(path.blockers) < len(best):
                    best = path.blockers
        found = best or frozenset()
        self.blockers |= found
        return found

    def _clear_of_scene(self, checks, vessel_id: str, grasp: Grasp) -> bool:
        """Whether an approach-and-lift misses every other vessel where it stands now."""
        world = self.scene_world
        vessel = self.lab.vessels[vessel_id]
        had = vessel_id in world.names
        if had:
            world.remove(vessel_id)  # the hand closes around it: not an obstacle to its own approach
        try:
            for q, holding in checks:
                if holding and world.attached is None:
                    world.attach_vessel(vessel, grasp.side)
                if world.in_collision(q):
                    return False
            return True
        finally:
            if world.attached is not None:
                world.detach()
            if had:
                _put(world, vessel, self.scene.poses[vessel_id])

    def _holding_clear(self, path, vessel, grasp, world=None) -> bool:
        world = world or self.static_world
        world.attach_vessel(vessel, grasp.side)
        try:
            return all(self._valid(q, world) for q in _check_subset(path, 0.02))
        finally:
            world.detach()

    def sample_pour(self, vessel_id: str, grasp: Grasp, target_id: str, target_pose: Pose):
        """Holding the vessel upright, its lip over the target's centre, the pouring joint free to tilt."""
        if vessel_id == target_id:
            return
        vessel = self.lab.vessels[vessel_id]
        target = self.lab.vessels[target_id]
        centre = target_pose.T[:3, 3]
        base_yaw = math.atan2(centre[1], centre[0])
        tilt = self._pour_tilt(vessel_id)  # where the flow starts: the lip is put over the centre there
        failures = []
        for offset in YAW_OFFSETS:
            yaw = base_yaw + offset
            R = _rot_z(yaw)
            for side in (1.0, -1.0):
                # the lip that goes down when the vessel is tilted about the approach (grasped x)
                lip_dir = -side * R[:, 1]
                axis_xy = centre[:2] - lip_dir[:2] * vessel.radius_m * 0.9
                z = centre[2] + target.height_m + POUR_CLEARANCE_M + grasp.side.height_m
                T_grasped = _frame((axis_xy[0], axis_xy[1], z), yaw)
                T_tcp = T_grasped @ np.linalg.inv(grasp.side.T_tcp_grasped)
                for q in self._side_grasp_ik(T_tcp, n=2):
                    q = self._lip_over(q, T_grasped, vessel, grasp, side, tilt, centre)
                    if q is None:
                        failures.append("no IK with the tilted lip over the target")
                        continue
                    last = len(q) - 1
                    room = (self.robot.upper[last] - q[last]) if side > 0 else (q[last] - self.robot.lower[last])
                    if room < POUR_ROOM_RAD:
                        failures.append("the pouring joint has too little travel")
                        continue
                    if not self._holding_clear([q], vessel, grasp):
                        failures.append("collides with the fixed scene")
                        continue
                    conf = Conf(q, f"pour {vessel_id} into {target_id}")
                    conf.pour_direction = int(side)
                    yield (conf,)
                failures.append(f"no IK at yaw {math.degrees(yaw):.0f} deg")
        yield StreamFailure(f"pour {vessel_id} into {target_id}: {failures[-1] if failures else 'no IK'}")

    def _pour_tilt(self, vessel_id: str) -> float:
        """The tilt at which the vessel's contents, as the scene has them, start to leave (geometry only)."""
        from chembt.chemistry import substance
        from chembt.control.geometry import TiltVolumeModel

        vessel = self.lab.vessels[vessel_id]
        liquid_ml = sum(self.scene.liquids.get(vessel_id, {}).values())
        inner_r, inner_h = vessel.radius_m - vessel.wall_m, vessel.height_m - vessel.wall_m
        if liquid_ml > 0:
            return TiltVolumeModel(inner_r, inner_h, liquid_ml).onset_tilt()
        solids = {k: g for k, g in self.scene.solids.get(vessel_id, {}).items() if g > 0}
        if not solids:
            return 0.0
        s = substance(max(solids, key=solids.get))
        bulk = s.bulk_density_g_per_ml or 1.0
        repose = math.radians(s.angle_of_repose_deg or 35.0)
        return TiltVolumeModel(inner_r, inner_h, sum(solids.values()) / bulk, repose, bulk).onset_tilt()

    def _lip_over(self, q, T_grasped, vessel, grasp: Grasp, side: float, tilt: float, centre):
        """Shift the upright pour pose until the lip, once the pouring joint has turned by ``tilt``
        (where the flow starts), is over the target's centre: a tall vessel's lip swings several
        centimetres outwards as it tilts, and a stream from there lands on the target's rim."""
        if tilt <= 0.0:
            return q
        last = len(q) - 1
        T_tcp_grasped = grasp.side.T_tcp_grasped
        rim_h = vessel.height_m - grasp.side.height_m  # the rim above the grasped frame
        rim = np.array([[vessel.radius_m * math.cos(a), vessel.radius_m * math.sin(a), rim_h, 1.0]
                        for a in np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False)])
        T_target = T_grasped.copy()
        for _ in range(3):
            q_tilted = np.array(q, dtype=float)
            q_tilted[last] += side * tilt
            points = (self.robot.fk(q_tilted, "tcp") @ T_tcp_grasped @ rim.T).T
            lip = points[int(np.argmin(points[:, 2]))]
            shift = centre[:2] - lip[:2]
            if np.linalg.norm(shift) < 0.003:
                return q
            T_target[:2, 3] += shift
            found = self._ik(T_target @ np.linalg.inv(T_tcp_grasped), q, n=1)
            if not found:
                return None
            q = found[0]
        return q

    def sample_view(self, vessel_id: str, pose: Pose):
        """The in-hand camera above the vessel, looking straight down at it."""
        camera = self.lab.camera
        vessel = self.lab.vessels[vessel_id]
        if camera.link != "tcp":
            yield StreamFailure(f"the camera is on {camera.link}; views are computed for a camera on the tcp")
            return
        T_tcp_camera = camera.T_link_camera
        top = pose.T[:3, 3] + np.array([0.0, 0.0, vessel.height_m])
        failures = 0
        for height in (VIEW_HEIGHT_M, VIEW_HEIGHT_M - 0.06, VIEW_HEIGHT_M + 0.06):
            T_camera = np.eye(4)
            T_camera[:3, :3] = np.diag([1.0, -1.0, -1.0])  # optical axis (z) down
            T_camera[:3, 3] = top + np.array([0.0, 0.0, height])
            solutions = self.robot.ik(T_camera, "tcp", q_seed=self.robot.home, n_solutions=3, objective="manipulability",
                                      upright_tolerance=0.03, tool=T_tcp_camera, rng=self.rng, timeout=0.08)
            for q in solutions:
                if self._valid(q, self.scene_world):
                    yield (Conf(q, f"view {vessel_id}"),)
                else:
                    failures += 1
        yield StreamFailure(f"no collision-free view of {vessel_id} ({failures} views in collision)")

    # -- motions ------------------------------------------------------------------------

    def _record(self, result) -> None:
        self.stats["motion_plans"] += 1
        self.stats["motion_time_s"] += result.stats.get("total_time_s", result.stats.get("plan_time_s", 0.0))

    def plan_free_motion(self, q1: Conf, q2: Conf):
        """An empty-handed motion: among the vessels as they stand, else against the fixed scene only."""
        if np.allclose(q1.q, q2.q):
            return
        yield from self._planned_backwards(q1, q2, None)
        for attempt in self._attempts():
            result = attempt(lambda planner, budget: planner.plan_to_config(q1.q, q2.q, constrained=False, time_budget=budget))
            if result.ok:
                yield (self._remember(q1, q2, None, Motion(result.trajectory, None, None, False, _check_subset(result.trajectory.positions))),)
            else:
                yield StreamFailure(f"free motion: {result.reason.value}: {result.message}")

    def _remember(self, q1: Conf, q2: Conf, grasp, motion: Motion) -> Motion:
        self._motions.setdefault((id(q1), id(q2), id(grasp)), []).append(motion)
        return motion

    def _planned_backwards(self, q1: Conf, q2: Conf, grasp):
        """Motions already planned from q2 to q1 (same grasp), run backwards: no new planning."""
        for motion in list(self._motions.get((id(q2), id(q1), id(grasp)), ())):
            self.stats["motions_reversed"] = self.stats.get("motions_reversed", 0) + 1
            yield (self._remember(q1, q2, grasp, _backwards(motion)),)

    def _attempts(self):
        """How a motion is sought, one stream call each: among the vessels as they stand
        (a short try, then a longer one: sampling-based planners fail at random), then
        against the fixed scene only (a path the collision tests may find blocked)."""
        def among_vessels(plan):
            result = plan(self.scene_planner, self.motion_budget_s / 3)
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

    def plan_holding_motion(self, q1: Conf, q2: Conf, vessel_id: str, grasp: Grasp):
        """Carrying a vessel: upright within 0.1 rad when it holds anything (the paper's constraint)."""
        if np.allclose(q1.q, q2.q):
            return
        vessel = self.lab.vessels[vessel_id]
        filled = self.scene.filled(vessel_id)
        liquid = self.scene.liquid(vessel_id)
        yield from self._planned_backwards(q1, q2, grasp)
        def plan(planner, budget):
            world = planner.world
            had = vessel_id in world.names
            world.attach_vessel(vessel, grasp.side)
            planner.scene_changed()
            try:
                return planner.plan_to_config(q1.q, q2.q, constrained=filled, tolerance=TOLERANCE_RAD,
                                              time_budget=budget, carrying_liquid=liquid)
            finally:
                world.detach()
                if had:
                    _put(world, vessel, self.scene.poses[vessel_id])
                planner.scene_changed()

        for attempt in self._attempts():
            result = attempt(plan)
            if result.ok:
                yield (self._remember(q1, q2, grasp, Motion(result.trajectory, vessel_id, grasp, filled, _check_subset(result.trajectory.positions))),)
            else:
                yield StreamFailure(f"{'upright ' if filled else ''}motion holding {vessel_id}: {result.reason.value}: {result.message}")

    # -- collision tests ----------------------------------------------------------------

    def test_cfree_traj(self, path, other_id: str, pose: Pose):
        """The arm (and what it holds) along ``path`` stays clear of ``other_id`` standing at ``pose``."""
        hit = self._hit(path, other_id, pose.T)
        if hit is None:
            yield ()
            return
        self.blockers.add(other_id)
        what = "approach to " + path.vessel if isinstance(path, PickPath) else ("carrying " + path.holding if path.holding else "free motion")
        yield StreamFailure(f"{what} hits {other_id} at {np.round(pose.T[:2, 3], 3).tolist()} ({', '.join('-'.join(c) for c in hit)})")

    def _hit(self, path, other_id: str, T_other: np.ndarray) -> list | None:
        """The contacts where ``path`` first meets movable vessel ``other_id`` at ``T_other``; None when clear."""
        world = self.probe_worlds.get(other_id)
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
        _put(world, self.lab.vessels[other_id], T_other)
        attached = False
        try:
            for q, holding in states:
                if holding and not attached and held is not None:
                    world.attach_vessel(self.lab.vessels[held], grasp.side)
                    attached = True
                if world.in_collision(q):
                    return world.contacts(q, first=True) or [("robot", other_id)]
        finally:
            if attached:
                world.detach()
        return None

    def _blocked_by(self, path) -> frozenset:
        """The movable vessels, where they stand now, that ``path`` runs into."""
        return frozenset(vid for vid in self.movable if self._hit(path, vid, self.scene.poses[vid]) is not None)

    def test_cfree_pose(self, vessel_id: str, pose: Pose, other_id: str, other_pose: Pose):
        """Two upright cylinders overlap when their axes are closer than their radii (plus 1 cm)."""
        if vessel_id == other_id:
            yield ()
            return
        a, b = self.lab.vessels[vessel_id], self.lab.vessels[other_id]
        d = float(np.hypot(*(pose.T[:2, 3] - other_pose.T[:2, 3])))
        if d >= a.radius_m + b.radius_m + 0.01:
            yield ()
