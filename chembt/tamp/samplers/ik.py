"""IK for a side grasp: pre-grasp, grasp and lifted configurations and the approach and lift
between them (``inverse-kinematics``), and what that tells about reach: whether a vessel can
be picked up where it stands, and which vessels are in the way of every grasp."""

from __future__ import annotations

import math

import numpy as np

from chembt.geometry import frame
from chembt.motion.timing import TimingError, time_path
from chembt.motion.trajectory import joint_line, thinned_path
from chembt.tamp.samplers.collision import CollisionTests
from chembt.tamp.samplers.grasp import GraspSampler
from chembt.tamp.samplers.scene import YAW_OFFSETS, Conf, Grasp, PickPath, Pose, SceneModel
from chembt.tamp.streams import Provided, StreamFailure
from chembt.world.glassware import approach_distance

APPROACH_M = 0.10  # pre-grasp stand-off along the approach
LIFT_M = 0.04  # lift after closing, before a carried move
MAX_PRE_JUMP_RAD = 0.6  # a pre-grasp further than this from the grasp (any joint) flips the arm
MAX_LIFT_JUMP_RAD = 0.4
AIRBORNE_FROM = 0.4  # the vessel leaves its support this far into the lift


class IKSampler:
    """Side-grasp configurations approaching from the robot's base; clear ones first, then one
    per set of vessels in the way (the task planner moves those)."""

    def __init__(self, model: SceneModel, grasps: GraspSampler, collisions: CollisionTests):
        self.model = model
        self.grasps = grasps
        self.collisions = collisions
        self._found: dict[str, tuple[np.ndarray, list[PickPath]]] = {}  # vessel -> (its pose, every approach there)

    def provides(self) -> list[Provided]:
        return [Provided("inverse-kinematics", self.sample, cost=0.5, prefix="q")]

    def sample(self, vessel_id: str, pose: Pose, grasp: Grasp, close_in: bool = True):
        """Pre-grasp, grasp and lifted configurations for a side grasp, approaching from the robot's side
        (``close_in``: also from the vessel's own stand-off where the usual one meets the fixed scene)."""
        crowded = []
        failure = None
        # the pick that showed a placement sampler this spot is reachable by this grasp: offered where a fresh
        # draw finds none (after the fresh ones, so that the streams draw as they did where those succeed),
        # in place of the short stand-off's
        known = pose.reached.get(grasp)
        for item in self.candidates(vessel_id, pose, grasp, close_in=close_in and known is None):
            if isinstance(item, StreamFailure):
                failure = item
            elif item[2].clear:
                yield item
            else:
                crowded.append(item)  # the hand meets another vessel: offered after the clear ones
        if known is not None:
            known[2].clear = self.clear_of_scene(known[2].check_states, vessel_id, grasp)  # as the scene is now
            if known[2].clear:
                yield known
            else:
                crowded.append(known)
        # Of the approaches that run into vessels, offer one per set of vessels in the way
        # (fewest first): the task planner moves those, and more samples blocked by the
        # same vessels would only cost it planning rounds.
        offered = set()
        for blockers, sample in sorted(
            ((self.collisions.blocked_by(c[2]), c) for c in crowded), key=lambda bc: len(bc[0])
        ):
            if blockers not in offered:
                offered.add(blockers)
                sample[2].blockers = blockers
                yield sample
        if failure is not None:
            yield failure

    def candidates(self, vessel_id: str, pose: Pose, grasp: Grasp, rng=None, close_in: bool = True):
        """Every approach-and-lift found for a side grasp (``clear`` set on each), as it is found, then one
        StreamFailure saying why the last candidate failed. ``rng``: another random stream than the samplers'.

        The pre-grasp stands APPROACH_M back along the approach; where the arm meets the fixed scene on
        that approach, the candidates are tried again, after all the others, from the vessel's own
        stand-off (chembt.world.glassware.approach_distance: the fingertips 3 cm clear of its wall, where the
        pick skill itself stands off when it plans a pick at run time), and kept only where they miss every
        other vessel too (where vessels must be moved anyway, the usual approaches stay the ones offered and
        kept free). On the compact bench as perception saw it (seed 0) the salt's only other approach ran
        into the sugar, the sugar's into the salt and the balance: neither could be moved first; 6.5 cm
        back, the salt's approach at +20 degrees misses the hotplate that panda7's wrist met from 10 cm."""
        model = self.model
        vessel = model.lab.vessels[vessel_id]
        bottom = pose.T[:3, 3]
        base_yaw = model.bearing(bottom)  # facing the vessel from the robot's base, wherever it stands
        T_tcp_grasped = grasp.side.T_tcp_grasped
        failures = []
        closer = []  # (yaw, T_tcp, q_grasp) whose approach from APPROACH_M met the fixed scene
        for offset in YAW_OFFSETS:
            yaw = base_yaw + offset
            T_grasped = frame(bottom + np.array([0.0, 0.0, grasp.side.height_m]), yaw)
            T_tcp = T_grasped @ np.linalg.inv(T_tcp_grasped)
            grasps = model.side_grasp_ik(T_tcp, n=2, rng=rng)
            for q_grasp in grasps:
                sample, why = self._pick(vessel_id, grasp, yaw, T_tcp, q_grasp, APPROACH_M, rng)
                if sample is None:
                    failures.append(why)
                    if why.startswith("approach"):
                        closer.append((yaw, T_tcp, q_grasp))
                    continue
                yield sample
            if not grasps:
                failures.append(f"no IK for the grasp at yaw {math.degrees(yaw):.0f} deg")
        stand_off = approach_distance(vessel.radius_m)
        # drawn from the probe stream: trying them must not shift what the streams draw where none is kept
        closer_rng = model.probe_rng if rng is None else rng
        for yaw, T_tcp, q_grasp in closer if close_in and stand_off < APPROACH_M else ():
            sample, why = self._pick(vessel_id, grasp, yaw, T_tcp, q_grasp, stand_off, closer_rng)
            if sample is None or not sample[2].clear:  # only a way round what moving vessels cannot clear
                failures.append(f"{why or 'approach meets other vessels'} ({1000 * stand_off:.0f} mm back)")
                continue
            yield sample
        yield StreamFailure(
            f"{vessel_id} at {np.round(bottom[:2], 3).tolist()}: " + (failures[-1] if failures else "no IK")
        )

    def _pick(self, vessel_id: str, grasp: Grasp, yaw: float, T_tcp, q_grasp, stand_off: float, rng):
        """(pre-grasp, lifted, PickPath) for the grasp configuration ``q_grasp`` at ``T_tcp``, its pre-grasp
        ``stand_off`` back along the approach, or (None, why not)."""
        model = self.model
        vessel = model.lab.vessels[vessel_id]
        T_pre = T_tcp.copy()
        T_pre[:3, 3] -= stand_off * T_tcp[:3, 2]
        T_lift = T_tcp.copy()
        T_lift[2, 3] += LIFT_M
        pre = model.ik(T_pre, q_grasp, rng=rng)
        lift = model.ik(T_lift, q_grasp, rng=rng)
        if not pre or not lift:
            return None, "no IK for the pre-grasp or lift"
        q_pre, q_lift = pre[0], model.with_room(lift[0], T_lift)  # the lift is where carries start and end
        if np.max(np.abs(q_pre - q_grasp)) > MAX_PRE_JUMP_RAD or np.max(np.abs(q_lift - q_grasp)) > MAX_LIFT_JUMP_RAD:
            return None, "pre-grasp or lift flips the arm"
        approach_path = joint_line(q_pre, q_grasp)
        lift_path = joint_line(q_grasp, q_lift)
        hit = model.first_contact(thinned_path(approach_path, 0.02))
        if hit:
            return None, f"approach at yaw {math.degrees(yaw):.0f} deg collides ({hit})"
        # the vessel leaves its support during the first centimetre of the lift:
        # check it clear of everything from there on
        airborne = lift_path[int(len(lift_path) * AIRBORNE_FROM) :]
        if not model.holding_clear(airborne, vessel_id, grasp):
            return None, f"lift at yaw {math.degrees(yaw):.0f} deg collides with the fixed scene"
        try:
            approach_traj = time_path(model.robot, approach_path, meta={"kind": "approach", "vessel": vessel_id})
            lift_traj = time_path(
                model.robot,
                lift_path,
                carrying_liquid=vessel.contents.liquid_ml > 0,
                meta={"kind": "lift", "vessel": vessel_id},
            )
        except TimingError as exc:  # report, try the next candidate
            return None, f"timing: {exc}"
        checks = [(q, False) for q in thinned_path(approach_path)] + [(q, True) for q in thinned_path(airborne)]
        path = PickPath(vessel_id, grasp, q_pre, q_grasp, q_lift, approach_traj, lift_traj, T_tcp, checks)
        path.clear = self.clear_of_scene(checks, vessel_id, grasp)
        path.close_in = stand_off < APPROACH_M
        return (Conf(q_pre, f"pre-grasp {vessel_id}"), Conf(q_lift, f"lifted {vessel_id}"), path), ""

    def clear_of_scene(self, checks, vessel_id: str, grasp: Grasp) -> bool:
        """Whether an approach-and-lift misses every other vessel where it stands now."""
        model = self.model
        world = model.scene_world
        vessel = model.lab.vessels[vessel_id]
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
                model.restore(world, vessel_id)

    def graspable_at(self, vessel_id: str, pose: Pose, grasps=None) -> bool:
        """Some side grasp (of ``grasps``; default: every one) reaches the vessel there without meeting
        another vessel, from the usual stand-off (the short one is a way round vessels boxed in where they
        stand, not a way to more spots): a spot to put it down is worth offering only if it can be picked up from there
        again. The pick found is kept with the pose (``Pose.reached``): the IK stream offers it for that
        grasp where a fresh draw misses it (panda8, the long bench's hotplate corner: one IK draw in four)."""
        if grasps is None:
            made = self.grasps.grasps(vessel_id)
            grasps = [] if isinstance(made, StreamFailure) else made
        for grasp in grasps:
            for sample in self.sample(vessel_id, pose, grasp, close_in=False):
                if not isinstance(sample, StreamFailure) and sample[2].clear:
                    pose.reached[grasp] = sample
                    return True
        return False

    def approaches(self, vessel_id: str, rng=None) -> list[PickPath]:
        """Every approach-and-lift of ``vessel_id`` where it stands now, over all its grasps, each with
        the movable vessels it runs into now (``blockers``; ``clear`` when none). ``rng``: another random
        stream than the samplers' (a probe that must not shift what the streams draw). Those found at this
        pose before (by :meth:`obstruction` too) are reused: the arm's states do not change, only what
        stands in their way."""
        T = self.model.scene.poses[vessel_id]
        known = self._found.get(vessel_id)
        paths = known[1] if known is not None and np.array_equal(known[0], T) else list(self._paths(vessel_id, rng))
        self._found[vessel_id] = (T.copy(), paths)
        for path in paths:
            path.blockers = self.collisions.blocked_by(path)
            path.clear = not path.blockers
        return paths

    def _paths(self, vessel_id: str, rng=None):
        """The approach-and-lift candidates of ``vessel_id`` where it stands, grasp after grasp, as found."""
        pose = Pose(vessel_id, self.model.scene.poses[vessel_id])
        made = self.grasps.grasps(vessel_id)
        for grasp in [] if isinstance(made, StreamFailure) else made:
            for sample in self.candidates(vessel_id, pose, grasp, rng=rng):
                if not isinstance(sample, StreamFailure):
                    yield sample[2]

    def obstruction(self, vessel_id: str) -> frozenset:
        """The vessels that stand in the way of every grasp of ``vessel_id`` now (the fewest
        found), or an empty set when some grasp reaches it. The planner moves these first:
        the paper's "reposition obstacles if necessary", as a goal of its own."""
        paths = []
        for path in self._paths(vessel_id):
            if path.clear:
                return frozenset()
            paths.append(path)
        self._found[vessel_id] = (self.model.scene.poses[vessel_id].copy(), paths)
        best = None
        for path in paths:
            path.blockers = self.collisions.blocked_by(path)
            if best is None or len(path.blockers) < len(best):
                best = path.blockers
        found = best or frozenset()
        self.model.blockers |= found
        return found
