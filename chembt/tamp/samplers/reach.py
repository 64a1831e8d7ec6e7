"""The arm's reach for a side grasp, from the robot model: how near and how far from its base
axis, at a given height, the TCP can hold an upright vessel approached along its bearing.

No bench's numbers: the reach is found with the robot's own IK (pinocchio) and self-collision
model (fcl), so a bench whose base stands elsewhere, or another arm, gets its own. The
placement sampler offers spots inside it (with a margin: at the very edge of its reach the arm
is stretched out and an upright carry rarely finds a path), and the planner's pre-check
(chembt.tamp.samplers.precheck) says by how much a vessel lies outside it.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chembt import effort
from chembt.collision import CollisionWorld
from chembt.geometry import frame
from chembt.robots import side_grasp

SCAN_FROM_M, SCAN_TO_M, SCAN_STEP_M = 0.10, 1.15, 0.05  # radii tried along the base's x axis
REFINE_STEPS = 5  # bisections at each edge: 5 cm / 2^5, about 1.6 mm
HEIGHT_STEP_M = 0.02  # reaches are computed (and cached) on heights rounded to this
IK_RESTARTS = 8  # restarts, not a wall-time limit: the same reach on a busy machine
IK_TIMEOUT_S = 1.0
SCAN_RADIUS_M = 0.03  # the vessel the scan pretends to hold: the hand's pose does not depend on it


@dataclass(frozen=True)
class Reach:
    """Side-grasp reach at one height (base frame): TCP on the vessel's axis, ``inner_m`` to ``outer_m``
    from the base's z axis."""

    height_m: float
    inner_m: float
    outer_m: float

    def shortfall(self, distance_m: float) -> float:
        """How far (m) ``distance_m`` lies outside the reach (0 when inside): positive beyond it, negative
        when too close to the base."""
        if distance_m > self.outer_m:
            return distance_m - self.outer_m
        if distance_m < self.inner_m:
            return distance_m - self.inner_m
        return 0.0


def side_grasp_reach(robot, height_m: float) -> Reach:
    """The reach of ``robot``'s side grasp with the TCP ``height_m`` above its base (cached per height
    step, in memory and in a file beside the robot's URDF: half a second per height, once per machine)."""
    return _reach(robot, round(float(height_m) / HEIGHT_STEP_M))


@functools.lru_cache(maxsize=256)
def _reach(robot, step: int) -> Reach:
    cache = _cache_file(robot)
    try:
        known = json.loads(cache.read_text())
    except (OSError, ValueError):
        known = {}
    if str(step) in known:
        inner, outer = known[str(step)]
        return Reach(step * HEIGHT_STEP_M, float(inner), float(outer))
    with effort.uncharged():  # once per machine: a cold cache must not spend a plan's budget
        reach = _computed(robot, step)
    known[str(step)] = [reach.inner_m, reach.outer_m]
    tmp = cache.with_name(f"{cache.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(known))
        os.replace(tmp, cache)
    except OSError:
        pass
    return reach


def _cache_file(robot) -> Path:
    urdf = Path(robot.urdf_path)
    key = hashlib.sha256(urdf.read_bytes() + Path(__file__).read_bytes()).hexdigest()[:16]
    return urdf.with_name(f"{urdf.stem}-reach-{key}.json")


def _computed(robot, step: int) -> Reach:
    height = step * HEIGHT_STEP_M
    world = CollisionWorld(robot)  # the arm's own links only: a grasp folding the hand into the arm is out
    rng = np.random.default_rng(step)

    def reachable(r: float) -> bool:
        return _holds(robot, world, r, height, rng)

    radii = np.arange(SCAN_FROM_M, SCAN_TO_M + 1e-9, SCAN_STEP_M)
    ok = [reachable(float(r)) for r in radii]
    if not any(ok):
        return Reach(height, 0.0, 0.0)
    first = ok.index(True)
    last = len(ok) - 1 - ok[::-1].index(True)
    inner = float(radii[first])
    if first > 0:  # refine between the last unreachable radius and the first reachable one
        inner = _edge(reachable, float(radii[first - 1]), inner)
    outer = float(radii[last])
    if last < len(radii) - 1:
        outer = _edge(reachable, float(radii[last + 1]), outer)
    return Reach(height, inner, outer)


def _edge(reachable, out: float, inside: float) -> float:
    """Bisect between an unreachable and a reachable radius; the reachable end."""
    for _ in range(REFINE_STEPS):
        mid = 0.5 * (out + inside)
        if reachable(mid):
            inside = mid
        else:
            out = mid
    return inside


def _holds(robot, world: CollisionWorld, r: float, height: float, rng) -> bool:
    """Whether some side-grasp configuration, on the robot's side-grasp branch and clear of its own links,
    holds an upright vessel's axis ``r`` ahead of the base at ``height``."""
    grasp = side_grasp(SCAN_RADIUS_M, 0.0)
    T_tcp = frame((r, 0.0, height)) @ np.linalg.inv(grasp.T_tcp_grasped)
    solutions = robot.ik(
        T_tcp,
        "tcp",
        q_seed=robot.side_grasp_seed(T_tcp),
        n_solutions=2,
        objective="pose",
        rng=rng,
        timeout=IK_TIMEOUT_S,
        max_restarts=IK_RESTARTS,
    )
    return any(robot.on_side_grasp_branch(q) and not world.in_collision(q) for q in solutions)
