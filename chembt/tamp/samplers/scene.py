"""The scene model every chemlab sampler shares, and the values the samplers make.

Like MoveIt Task Constructor's planning scene under its stages: one model of where things
are (:class:`Scene`, the planner's belief between goals) and the collision worlds built
from it, read by every sampler (grasp, placement, IK, pour, view, motion, collision test),
each of which is a separate object with one job (chembt.tamp.samplers).

Collisions are split the way PDDLStream's examples split them. A motion is planned in the
scene as it stands when the goal is planned (every vessel where it is); if that fails, a
second sample is planned against the fixed scene only (table, devices and the vessels that
never move). Whether a trajectory clears one movable vessel at one pose is a separate test
stream (``test-cfree-traj``), so the task planner can see that a beaker is in the way, and
move it first.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from chembt.collision import CollisionWorld
from chembt.motion.trajectory import Trajectory, thinned_path
from chembt.robots.grasp import SideGrasp
from chembt.robots.ik import DISTINCT_RAD, free_joint, joint_room, widen_room

TOLERANCE_RAD = 0.1  # the paper's upright tolerance while carrying
SPARE_IK_SOLUTIONS = 3  # side-grasp IK solutions sought beyond those wanted where some are off the robot's branch
LAST_JOINT_TIGHT_RAD = 0.4  # a 7-joint side grasp leaving its last joint less room than this is moved (side_grasp_ik)
LAST_JOINT_ROOM_RAD = 0.8  # ... along its self-motion until the joint has this much, or as much as it gets
JOINT_TIGHT_RAD = 0.15  # a 7-joint side grasp leaving any joint less room than this is moved (side_grasp_ik)...
JOINT_ROOM_RAD = 0.3  # ... along its self-motion until every joint has this much, or its least room grows no more
PROBE_SEED = 7  # the probes' stream where the samplers' generator cannot jump ahead
YAW_OFFSETS = (0.0, 0.35, -0.35, 0.7, -0.7)  # headings tried about the one from the robot's base


# ------------------------------------------------------------------ values the samplers make


@dataclass(eq=False)
class Pose:
    vessel: str
    T: np.ndarray  # the vessel's bottom centre in the world
    # grasp -> the clear pick (pre-grasp, lifted, PickPath) that showed a placement sampler the spot is reachable
    # by that grasp; the IK stream offers it where a fresh IK draw does not find it again
    reached: dict = field(default_factory=dict, repr=False)

    def to_json(self):
        return np.round(self.T, 6).tolist()


@dataclass(eq=False)
class Grasp:
    vessel: str
    side: SideGrasp

    def to_json(self):
        return {
            "height_m": round(self.side.height_m, 4),
            "T_tcp_grasped": np.round(self.side.T_tcp_grasped, 6).tolist(),
        }


@dataclass(eq=False)
class Conf:
    q: np.ndarray
    label: str = ""
    pour_direction: int | None = None  # pour poses only: the way the pouring joint turns (+1 or -1)
    offsets: list | None = None  # powder pour poses only: (tilt, dx, dy, dz) the hand follows (PourSampler)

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
    close_in: bool = False  # the pre-grasp at the vessel's own stand-off, not APPROACH_M (IKSampler.candidates)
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
    def from_lab(cls, lab, q: np.ndarray, poses: dict[str, np.ndarray] | None = None) -> Scene:
        """The layout's scene; ``poses`` (e.g. perceived ones) override the nominal poses."""
        chosen = {vid: np.array(v.pose, dtype=float) for vid, v in lab.vessels.items()}
        for vid, T in (poses or {}).items():
            chosen[vid] = np.asarray(T, dtype=float)
        return cls(
            chosen,
            np.asarray(q, dtype=float),
            {vid: dict(v.contents.liquids) for vid, v in lab.vessels.items()},
            {vid: dict(v.contents.solids) for vid, v in lab.vessels.items()},
        )

    def filled(self, vessel_id: str) -> bool:
        return any(v > 0 for v in self.liquids[vessel_id].values()) or any(
            v > 0 for v in self.solids[vessel_id].values()
        )

    def liquid(self, vessel_id: str) -> bool:
        return any(v > 0 for v in self.liquids[vessel_id].values())


# ------------------------------------------------------------------ the shared model


class SceneModel:
    """One robot in one lab, the scene's belief, and the collision worlds built from it.

    ``static_world``: table, devices and the vessels that never move. ``scene_world``: that
    and every movable vessel where the scene says it stands. ``probe_worlds``: one world per
    movable vessel holding only it (the collision tests). ``rng`` is the one random stream
    all samplers draw from, so that a seed plans the same way whichever sampler runs first.
    """

    def __init__(self, robot, lab, scene: Scene, rng=None):
        self.robot = robot
        self.lab = lab
        self.scene = scene
        self.base = np.asarray(lab.robot.base, dtype=float)  # the robot's base in the world (the layout's)
        self.base_from_world = np.linalg.inv(self.base)
        self.rng = (
            rng if isinstance(rng, np.random.Generator) else np.random.default_rng(0 if rng is None else rng)
        )  # never the OS's entropy
        # probes that must not shift what the streams draw (a clearing placement's look at the approaches it
        # must leave free) draw from a stream jumped far ahead of the samplers' own, fixed by the seed too
        jumped = getattr(self.rng.bit_generator, "jumped", None)  # PCG64's (default_rng) and the others that jump
        self.probe_rng = np.random.Generator(jumped()) if jumped is not None else np.random.default_rng(PROBE_SEED)
        self.movable = {vid for vid, v in lab.vessels.items() if v.max_carry_ml > 0}
        self.static_world = CollisionWorld.from_lab(robot, lab)
        self.scene_world = CollisionWorld.from_lab(robot, lab)
        for vid in lab.vessels:
            if vid in self.movable:
                self.static_world.remove(vid)
            else:
                self.put(self.static_world, vid, scene.poses[vid])
            self.put(self.scene_world, vid, scene.poses[vid])
        self.probe_worlds = {}
        for vid in self.movable:
            world = CollisionWorld(robot)
            self.put(world, vid, scene.poses[vid])
            self.probe_worlds[vid] = world
        self.stats = {"motion_plans": 0, "motion_time_s": 0.0}
        self.blockers: set[str] = set()  # movable vessels some trajectory was found to hit
        self.keep_clear: set[str] = set()  # vessels whose reach placements must stay out of

    # -- frames: scene poses are in the world, the robot's FK, IK and collision worlds in its base frame

    def to_base(self, T_world: np.ndarray) -> np.ndarray:
        """A world pose in the robot's base frame (where FK, IK and the collision worlds answer)."""
        return self.base_from_world @ np.asarray(T_world, dtype=float)

    def in_base(self, point_world) -> np.ndarray:
        """A world point (x, y[, z]) in the robot's base frame (z = 0 when only x, y are given)."""
        p = np.zeros(4)
        p[3] = 1.0
        p[: len(point_world)] = point_world
        return (self.base_from_world @ p)[:3]

    def bearing(self, point_world) -> float:
        """The world heading (rad) from the robot's base to a point: a hand approaching it faces this way."""
        d = np.asarray(point_world, dtype=float)[:2] - self.base[:2, 3]
        return float(np.arctan2(d[1], d[0]))

    def reach_of(self, point_world) -> float:
        """The horizontal distance (m) from the robot's base axis to a world point."""
        d = np.asarray(point_world, dtype=float)[:2] - self.base[:2, 3]
        return float(np.hypot(d[0], d[1]))

    def put(self, world, vessel_id: str, T_bottom: np.ndarray) -> None:
        """(Re)place a vessel's cylinder in a collision world, standing on ``T_bottom`` (world)."""
        if vessel_id in world.names:
            world.remove(vessel_id)
        world.add_vessel(self.lab.vessels[vessel_id], self.to_base(T_bottom))

    def restore(self, world, vessel_id: str) -> None:
        """Put a vessel back where the scene says it stands."""
        self.put(world, vessel_id, self.scene.poses[vessel_id])

    def scene_updated(self) -> None:
        """Move the scene world's vessels to where the scene now says they are."""
        for vid in self.movable:
            self.restore(self.scene_world, vid)

    # -- IK and validity, for every sampler --------------------------------------------

    def ik(self, T_world_tcp: np.ndarray, seed: np.ndarray, n: int = 1, rng=None) -> list[np.ndarray]:
        """Configurations putting the TCP at a world pose (``rng``: another random stream than the samplers')."""
        return self.robot.ik(
            self.to_base(T_world_tcp),
            "tcp",
            q_seed=seed,
            n_solutions=n,
            objective="pose",
            rng=self.rng if rng is None else rng,
            timeout=0.05,
        )

    def side_grasp_ik(self, T_world_tcp: np.ndarray, n: int = 1, rng=None) -> list[np.ndarray]:
        """Configurations holding a side grasp at ``T_world_tcp``, all on the robot's side-grasp
        branch (an upright carry cannot join two branches), nearest the branch's seed first;
        panda7's last joint kept off its limits (below)."""
        robot = self.robot
        if not robot.side_grasp_branch_matters:
            return self.ik(T_world_tcp, robot.home, n, rng)
        T_base_tcp = self.to_base(T_world_tcp)
        candidates = robot.ik(
            T_base_tcp,
            "tcp",
            q_seed=robot.side_grasp_seed(T_base_tcp),
            n_solutions=n + SPARE_IK_SOLUTIONS,
            objective="pose",
            rng=self.rng if rng is None else rng,
            timeout=0.08,
        )
        on_branch = [q for q in candidates if robot.on_side_grasp_branch(q)][:n]
        freed: list[np.ndarray] = []
        for q in on_branch:
            q = self.with_room(q, T_world_tcp)
            if all(np.linalg.norm(q - f) > DISTINCT_RAD for f in freed):
                freed.append(q)
        return freed

    def with_room(self, q: np.ndarray, T_world_tcp: np.ndarray) -> np.ndarray:
        """A 7-joint side-grasp configuration moved along the arm's self-motion (the same TCP pose,
        the same branch) where it leaves a joint near its limit; ``q`` itself for panda8 (its servo
        holds every side grasp with the wrist straight) or where nothing needs or gains room."""
        robot = self.robot
        if not robot.side_grasp_branch_matters:
            return q
        T_base_tcp = self.to_base(T_world_tcp)
        # the last joint keeps the vessel level while the arm carries it: a grasp that leaves it
        # near its limit makes every upright carry from there hard (mirrored_lab's balance: 0.12 rad,
        # 2 s of effort and four more motions)
        last = robot.dof - 1
        if min(q[last] - robot.lower[last], robot.upper[last] - q[last]) < LAST_JOINT_TIGHT_RAD:
            moved = free_joint(robot, q, T_base_tcp, last, LAST_JOINT_ROOM_RAD)
            q = moved if robot.on_side_grasp_branch(moved) else q
        # reaching far and low, the shoulder and the turned-over wrist both end near their limits at
        # the seed's end of the self-motion (the paper bench's balance 4 cm further out, as perception
        # saw it: 0.0-0.1 rad); the motion planner's raised carry refuses an end pinned at a limit
        if joint_room(robot, q).min() < JOINT_TIGHT_RAD:
            moved = widen_room(robot, q, T_base_tcp, JOINT_ROOM_RAD)
            q = moved if robot.on_side_grasp_branch(moved) else q
        return q

    def valid(self, q: np.ndarray, world=None) -> bool:
        world = world or self.static_world
        return bool(self.robot.within_limits(q)) and not world.in_collision(q)

    def first_contact(self, states, world=None) -> str:
        """The first collision along ``states`` as 'a-b' text, or '' when they are all clear."""
        world = world or self.static_world
        for q in states:
            if not self.robot.within_limits(q):
                return "joint limits"
            if world.in_collision(q):
                return ", ".join("-".join(pair) for pair in world.contacts(q, first=True)) or "collision"
        return ""

    def holding_clear(self, path, vessel_id: str, grasp: Grasp, world=None) -> bool:
        """Whether the arm holding ``vessel_id`` by ``grasp`` is clear of ``world`` (default: the fixed scene) along ``path``."""
        world = world or self.static_world
        world.attach_vessel(self.lab.vessels[vessel_id], grasp.side)
        try:
            return all(self.valid(q, world) for q in thinned_path(path, 0.02))
        finally:
            world.detach()
