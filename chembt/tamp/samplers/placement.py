"""Placements: free spots on the table or on a device's top where a vessel can be set down
and picked up again (``sample-placement``, ``sample-placement-on``)."""

from __future__ import annotations

import math

import numpy as np

from chembt.geometry import frame
from chembt.tamp.samplers.ik import IKSampler
from chembt.tamp.samplers.reach import side_grasp_reach
from chembt.tamp.samplers.scene import Pose, SceneModel
from chembt.tamp.streams import Provided, StreamFailure

HAND_HALF_WIDTH_M = 0.11  # the Franka Hand is 0.2 m across the fingers' closing direction
HAND_CLEARANCE_M = 0.06  # free space kept around a vessel when another is set down
APPROACH_CORRIDOR_M = 0.22  # how far in front of a vessel (towards the robot's base) its approach reaches
PLACEMENT_REACH_FRACTION = 0.8  # spots within this part of the arm's side-grasp reach (its edge: no upright carry)
PLACEMENT_BEARING_RAD = math.radians(100.0)  # spots at most this far round from the base's x axis (either way)
PLACEMENT_STEP_M = 0.03
SPOTS_PER_CALL = 8  # free spots tried in one stream call before it reports back (a crowded bench has many)
PLACEMENT_BAND_M = 0.25  # spots are offered nearest band first, shuffled within a band
DEVICE_PLACEMENT_STEP_M = 0.02  # a device's top is small: a finer grid
DEVICE_EDGE_M = 0.005  # a vessel set on a device's top stands this far inside its edge
DEVICE_CLEARANCE_M = 0.025  # gap kept to vessels on the same top (the hand's clearance is checked by IK)


class PlacementSampler:
    """Spots to set a vessel down, each one it can be picked up from again (IK and collision checks)."""

    def __init__(self, model: SceneModel, ik: IKSampler):
        self.model = model
        self.ik = ik
        self._kept: dict[str, list] = {}  # served vessel -> the approaches a placement must leave free
        # while vessels are moved out of a stock's way: the vessels still to be picked up (the stock, the blockers
        # not yet moved), whose approaches a placement must leave free, and the vessels being moved
        self.serving: frozenset[str] = frozenset()
        self.clearing: frozenset[str] = frozenset()

    def serve(self, serving: frozenset, clearing: frozenset) -> None:
        """Placements from now on leave approaches to ``serving`` free, those that only ``clearing`` blocks now
        (the vessels being moved out of the way): see :meth:`blocks`."""
        self.serving, self.clearing = frozenset(serving), frozenset(clearing)
        self._kept.clear()

    def scene_changed(self) -> None:
        """Vessels moved: the approaches found free before may not be."""
        self._kept.clear()

    def provides(self) -> list[Provided]:
        return [
            Provided("sample-placement", self.sample, cost=0.1, prefix="p"),
            Provided("sample-placement-on", self.sample, cost=0.1, prefix="p"),
        ]

    def sample(self, vessel_id: str, surface: str):
        """Free spots on the table within reach, clear of devices and of vessels where they stand
        now, from which the vessel can be picked up again; spots on a 3 cm grid, the nearest first
        (a short carry), in random order within each band.
        ``surface`` a device id: spots on that device's top (see :meth:`on_device`)."""
        model = self.model
        lab = model.lab
        if surface in lab.devices:
            yield from self.on_device(vessel_id, lab.devices[surface])
            return
        vessel = lab.vessels[vessel_id]
        r = vessel.radius_m + 0.02
        spots = [
            (x, y)
            for x, y in self.table_spots(vessel_id, 0.0)
            if on_table(lab.table, x, y, r) and not any(near_device(d, x, y, r) for d in lab.devices.values())
        ]
        here = model.scene.poses[vessel_id][:2, 3]
        model.rng.shuffle(spots)
        spots.sort(key=lambda s: int(math.hypot(s[0] - here[0], s[1] - here[1]) / PLACEMENT_BAND_M))
        served = sorted(self.serving - {vessel_id})
        leaving = f" that leaves {', '.join(served)} an approach" if served else ""
        yield from self.reachable(
            vessel_id,
            self.leaving_approaches(vessel_id, spots),
            SPOTS_PER_CALL,
            lambda n: f"{vessel_id} could not be grasped at {n} free spots tried",
            lambda n: f"no free spot on the {surface} for {vessel_id}{leaving} ({n} tried)",
        )

    def reachable(self, vessel_id: str, poses, every: int, why, last, fits=None):
        """The poses (that also ``fits``) from which ``vessel_id`` can be picked up again, as stream samples:
        first those a grasp the plan can hold it by reaches (GraspSampler.bound: a plan sets a vessel down by
        the grasp it picked it up with), then those only its other grasps reach; a StreamFailure ``why(n)``
        every ``every`` poses tried that gave none, and ``last(n)`` at the end (``n``: poses tried).

        On the long bench panda8's first spot for the ethanol, past the hotplate, was reachable by the
        ethanol's higher grasp; the plan held it by the lower one, whose IK there failed, and Fast Downward
        was called three more times (2.7 -> 7.0 s of effort)."""
        grasps = self.ik.grasps
        later = []
        tried = 0
        for pose in poses:
            tried += 1
            made, bound = grasps.grasps(vessel_id), grasps.bound(vessel_id)
            others = [g for g in made if all(g is not b for b in bound)] if isinstance(made, list) else []
            held = self.ik.graspable_at(vessel_id, pose, bound)
            if (held or (others and self.ik.graspable_at(vessel_id, pose, others))) and (fits is None or fits(pose)):
                if held:
                    yield (pose,)
                    continue
                later.append(pose)
            if tried % every == 0:
                yield StreamFailure(why(tried))
        for pose in later:
            yield (pose,)
        yield StreamFailure(last(tried))

    def leaving_approaches(self, vessel_id: str, spots):
        """The table poses among ``spots`` (x, y) out of every other vessel's way: clear of the hand's corridors
        (:func:`in_the_way`), then, while ways are cleared, of the approaches the vessels still to be picked up
        need (:meth:`blocks`): those that block none first, then those that leave each of them one."""
        model = self.model
        vessels = model.lab.vessels
        r = vessels[vessel_id].radius_m + 0.02
        later = []
        for x, y in spots:
            if any(
                in_the_way(
                    x,
                    y,
                    r,
                    T[:3, 3],
                    vessels[o].radius_m,
                    model.base[:2, 3],
                    o in model.movable,
                    o in model.keep_clear,
                )
                for o, T in model.scene.poses.items()
                if o != vessel_id
            ):
                continue
            pose = Pose(vessel_id, frame((float(x), float(y), 0.0)))
            blocked = self.blocks(vessel_id, pose)
            if blocked == 0:
                yield pose
            elif blocked is not None:
                later.append(pose)
        yield from later

    def blocks(self, vessel_id: str, pose: Pose) -> int | None:
        """How many approaches of the vessels still to be picked up while ways are cleared (``serving``:
        the stock, the blockers not yet moved) ``vessel_id`` set down at ``pose`` would run into; None when it
        would block every one of a vessel's. 0 outside a clearing.

        The corridor rule (:func:`in_the_way`) keeps the hand's way free; the arm's links sweep wider, and
        how much wider is the robot's: on the long bench panda7's turned-over wrist (links 5-7) met an
        ethanol beaker set down 24 cm short of the sugar on every approach to it, and the task planner moved
        the ethanol, the alum and new sugar samples in turn. Only approaches that the vessels being moved
        (``clearing``) alone block now count: one that something staying put blocks is no way anyway.
        Collision queries only (the served vessels' approaches are found once per clearing goal)."""
        served = sorted(self.serving - {vessel_id})
        hit = self.ik.collisions.hit
        count = 0
        for other in served:
            paths = self.kept(other)
            blocked = sum(hit(path, vessel_id, pose.T) is not None for path in paths)
            if paths and blocked == len(paths):
                return None
            count += blocked
        return count

    def kept(self, vessel_id: str) -> list:
        """``vessel_id``'s approaches where it stands that no vessel blocks but those being moved out of the way
        (found from the model's probe stream, so that asking does not shift what the streams draw)."""
        if vessel_id not in self._kept:
            paths = self.ik.approaches(vessel_id, rng=self.model.probe_rng)
            self._kept[vessel_id] = [p for p in paths if p.blockers <= self.clearing]
        return self._kept[vessel_id]

    def on_device(self, vessel_id: str, device):
        """Spots on ``device``'s top (a beaker set on the balance to be weighed), the nearest first.

        The whole footprint stands on the top, clear of the vessels already there; the
        vessel can be picked up from the spot, and every movable vessel on the same top can
        still be picked up with it standing there (IK and collision checks, not the table's
        corridor rule: a balance's top is too small for that rule to leave any room).
        """
        model = self.model
        vessels = model.lab.vessels
        r = vessels[vessel_id].radius_m
        hx, hy = device.size_m[0] / 2 - r - DEVICE_EDGE_M, device.size_m[1] / 2 - r - DEVICE_EDGE_M
        if hx < 0 or hy < 0:
            yield StreamFailure(f"{vessel_id} (radius {r * 1000:.0f} mm) does not fit on the top of {device.id}")
            return
        top = device.top_height_m
        others = [(o, T) for o, T in model.scene.poses.items() if o != vessel_id]
        sharing = {o for o, T in others if stands_on(device, T)}
        inner, outer = self.reach_band(vessel_id, top)
        spots = []
        for lx in np.arange(-hx, hx + 1e-9, DEVICE_PLACEMENT_STEP_M):
            for ly in np.arange(-hy, hy + 1e-9, DEVICE_PLACEMENT_STEP_M):
                x, y = (device.pose @ np.array([lx, ly, 0.0, 1.0]))[:2]
                if not inner <= model.reach_of((x, y)) <= outer:
                    continue
                room = min(
                    (math.hypot(x - T[0, 3], y - T[1, 3]) - r - vessels[o].radius_m for o, T in others), default=1.0
                )
                if room < DEVICE_CLEARANCE_M:
                    continue
                if any(
                    in_the_way(
                        x,
                        y,
                        r + 0.02,
                        T[:3, 3],
                        vessels[o].radius_m,
                        model.base[:2, 3],
                        o in model.movable,
                        o in model.keep_clear,
                    )
                    for o, T in others
                    if o not in sharing
                ):
                    continue
                spots.append((float(x), float(y)))
        # the nearest to where the vessel stands first (a short carry: panda7 found no upright carry to
        # the roomier spots beyond the water beaker, and gave up weighing the salt by difference)
        here = model.scene.poses[vessel_id][:2, 3]
        spots.sort(key=lambda s: math.hypot(s[0] - here[0], s[1] - here[1]))
        yield from self.reachable(
            vessel_id,
            (Pose(vessel_id, frame((x, y, top))) for x, y in spots),
            4,
            lambda n: (
                f"{vessel_id}: no spot on the top of {device.id} that leaves it and its neighbours graspable "
                f"({n} tried)"
            ),
            lambda n: f"no room on the top of {device.id} for {vessel_id} ({len(spots)} free spots, {n} tried)",
            lambda pose: all(self.still_graspable(o, vessel_id, pose) for o in sorted(sharing & model.movable)),
        )

    def reach_band(self, vessel_id: str, support_z: float) -> tuple[float, float]:
        """The distances from the base's axis (m) a vessel standing at world height ``support_z`` may be put at:
        the arm's side-grasp reach at its grasp height (from the robot model), the far edge kept clear."""
        model = self.model
        vessel = model.lab.vessels[vessel_id]
        z = model.in_base((0.0, 0.0, support_z))[2] + grasp_height(vessel)
        reach = side_grasp_reach(model.robot, z)
        return reach.inner_m, PLACEMENT_REACH_FRACTION * reach.outer_m

    def table_spots(self, vessel_id: str, support_z: float) -> list[tuple[float, float]]:
        """World (x, y) of a grid in the robot's base frame (3 cm, centred on the base), within the arm's
        reach band and bearing: where a vessel may be set down, whatever the base's pose on the table."""
        model = self.model
        inner, outer = self.reach_band(vessel_id, support_z)
        n = int(outer / PLACEMENT_STEP_M)
        out = []
        for i in range(-n, n + 1):
            for k in range(-n, n + 1):
                bx, by = i * PLACEMENT_STEP_M, k * PLACEMENT_STEP_M
                if not inner <= math.hypot(bx, by) <= outer or abs(math.atan2(by, bx)) > PLACEMENT_BEARING_RAD:
                    continue
                x, y = (model.base @ np.array([bx, by, 0.0, 1.0]))[:2]
                out.append((float(x), float(y)))
        return out

    def still_graspable(self, other_id: str, vessel_id: str, pose: Pose) -> bool:
        """Whether ``other_id`` can still be picked up where it stands with ``vessel_id`` set down at ``pose``."""
        model = self.model
        world = model.scene_world
        model.put(world, vessel_id, pose.T)
        try:
            return self.ik.graspable_at(other_id, Pose(other_id, model.scene.poses[other_id]))
        finally:
            model.restore(world, vessel_id)


def stands_on(device, T: np.ndarray) -> bool:
    """Whether a vessel with bottom pose ``T`` stands on ``device``'s top."""
    local = np.linalg.inv(device.pose) @ np.array([T[0, 3], T[1, 3], 0.0, 1.0])
    return (
        abs(local[0]) <= device.size_m[0] / 2
        and abs(local[1]) <= device.size_m[1] / 2
        and abs(T[2, 3] - device.top_height_m) < 0.01
    )


def in_the_way(x, y, r, other, other_r, base_xy=(0.0, 0.0), movable: bool = True, wide: bool = False) -> bool:
    """Too close to another vessel, or in the corridor a hand takes to reach it from the
    robot's base at ``base_xy`` (the hand is 0.2 m wide): a vessel set down there would block it."""
    if math.hypot(x - other[0], y - other[1]) < r + other_r + HAND_CLEARANCE_M:
        return True
    if not movable:
        return False
    dx, dy = other[0] - base_xy[0], other[1] - base_xy[1]
    reach = math.hypot(dx, dy)
    if reach < 1e-6:
        return False
    ux, uy = dx / reach, dy / reach
    along = (other[0] - x) * ux + (other[1] - y) * uy  # how far towards the robot from the vessel
    across = abs((x - other[0]) * uy - (y - other[1]) * ux)
    if wide:  # the vessel the way is being cleared to: keep the hand's and the wrist's way free
        if -0.05 <= along <= 0.18:
            return across < r + other_r + HAND_HALF_WIDTH_M
        return 0.18 < along <= 2 * APPROACH_CORRIDOR_M and across < r + 0.08
    return 0.0 <= along <= APPROACH_CORRIDOR_M and across < r + HAND_HALF_WIDTH_M * 0.7


def on_table(table, x, y, r) -> bool:
    """Whether a footprint of radius ``r`` at world (x, y) stands wholly on the table (the layout's extent)."""
    cx, cy = table.center_xy
    return abs(x - cx) <= table.size_m[0] / 2 - r and abs(y - cy) <= table.size_m[1] / 2 - r


def grasp_height(vessel) -> float:
    """About where a side grasp holds ``vessel``: half its height (the arm's reach changes by millimetres
    over a vessel's height, so the grasp sampler's own choice does not matter here)."""
    return 0.5 * vessel.height_m


def near_device(device, x, y, r) -> bool:
    """Whether a vessel of radius ``r`` at (x, y) would overlap ``device``'s footprint."""
    local = np.linalg.inv(device.pose) @ np.array([x, y, 0.0, 1.0])
    return abs(local[0]) <= device.size_m[0] / 2 + r and abs(local[1]) <= device.size_m[1] / 2 + r
