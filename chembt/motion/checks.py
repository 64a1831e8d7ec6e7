"""Independent checks of planned paths and timed trajectories.

Nothing the planner returns is trusted on its own word: a path is checked at a fine joint
resolution, a timed trajectory at the control rate, for the joint limits, the tilt of the
carried vessel and collisions. A check answers a list of :class:`Violation` (empty: fine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chembt.motion.constraint import VESSEL_AXIS_IN_TCP, VESSEL_FRAME, UprightAxis
from chembt.motion.timing import LimitScale, as_scale, densify
from chembt.motion.trajectory import Trajectory

PATH_RESOLUTION_RAD = 0.01
"""Largest joint step between two checked states of a path (and between two collision
checks along a timed trajectory): 0.01 rad moves a point 0.8 m from the joint by 8 mm,
less than the collision world's clearance margin."""

LIMIT_SLACK = 1.02
"""Finite differences of a 1 ms trajectory approximate its true derivatives to within a
fraction of a percent; 2 % keeps that numerical noise from reading as a violation."""

POSITION_SLACK_RAD = 1e-6


@dataclass(frozen=True)
class Violation:
    """One failed check: what, where (sample index and time), by how much."""

    kind: str  # position_limit | velocity_limit | acceleration_limit | jerk_limit | tilt | collision
    index: int
    time_s: float | None
    value: float
    limit: float
    message: str

    def __str__(self) -> str:
        at = f"t={self.time_s:.3f} s" if self.time_s is not None else f"state {self.index}"
        return f"{self.kind} at {at}: {self.message}"


def _first(kind, mask_or_values, limit, message, dt=None) -> list[Violation]:
    values = np.asarray(mask_or_values)
    bad = np.flatnonzero(values > limit)
    if len(bad) == 0:
        return []
    i = int(bad[0])
    return [
        Violation(
            kind,
            i,
            None if dt is None else i * dt,
            float(values[i]),
            float(limit),
            f"{message} ({len(bad)} samples; first {values[i]:.4g} > {limit:.4g})",
        )
    ]


def _limit_violations(robot, q: np.ndarray, dt: float | None) -> list[Violation]:
    out = []
    lower = np.asarray(robot.lower) - POSITION_SLACK_RAD
    upper = np.asarray(robot.upper) + POSITION_SLACK_RAD
    excess = np.maximum(lower - q, q - upper).max(axis=1)
    out += _first("position_limit", excess, 0.0, "joint beyond its position limit by", dt)
    return out


TILT_STEP_RAD = 0.002
"""The tilt is evaluated at samples at most this far apart in summed joint motion. The
frame's angular speed is at most the sum of the joint speeds (unit joint axes), so the
tilt between two evaluated samples exceeds theirs by at most half this step; the check
subtracts that from the tolerance, which makes skipping samples exact, not a guess."""


def _tilt_violations(
    upright: UprightAxis, q: np.ndarray, tolerance: float, dt: float | None
) -> tuple[list[Violation], float]:
    steps = np.concatenate([[0.0], np.abs(np.diff(q, axis=0)).sum(axis=1)]) if len(q) > 1 else np.zeros(1)
    indices, travelled = [0], 0.0
    for i in range(1, len(q)):
        travelled += steps[i]
        if travelled >= TILT_STEP_RAD or i == len(q) - 1:
            indices.append(i)
            travelled = 0.0
    tilts = np.zeros(len(q))
    tilts[indices] = [upright.tilt(q[i]) for i in indices]
    bound = tolerance - 0.5 * TILT_STEP_RAD if np.isfinite(tolerance) else tolerance
    return _first("tilt", tilts, bound, "vessel tilted beyond tolerance", dt), float(tilts.max(initial=0.0))


def _collision_violations(
    world, q: np.ndarray, dt: float | None, stride_rad: float = PATH_RESOLUTION_RAD
) -> list[Violation]:
    """Check states spaced at most stride_rad apart in every joint (and both ends)."""
    if world is None:
        return []
    indices = [0]
    for i in range(1, len(q)):
        if np.max(np.abs(q[i] - q[indices[-1]])) >= stride_rad:
            indices.append(i)
    if indices[-1] != len(q) - 1:
        indices.append(len(q) - 1)
    for i in indices:
        if world.in_collision(q[i]):
            return [
                Violation(
                    "collision", i, None if dt is None else i * dt, 1.0, 0.0, "arm or carried vessel in collision"
                )
            ]
    return []


def resample_path(path: np.ndarray, resolution: float = PATH_RESOLUTION_RAD) -> np.ndarray:
    """States on the straight joint segments of a path, no step above ``resolution``."""
    return densify(np.asarray(path, dtype=float), resolution) if len(path) > 1 else np.asarray(path, dtype=float)


def check_path(
    robot,
    world,
    path,
    constrained: bool,
    tolerance: float = 0.1,
    *,
    frame: str = VESSEL_FRAME,
    axis=VESSEL_AXIS_IN_TCP,
    resolution: float = PATH_RESOLUTION_RAD,
    collisions: bool = True,
) -> list[Violation]:
    """Limits, tilt (if constrained) and collisions along a path at ``resolution``."""
    q = resample_path(np.asarray(path, dtype=float), resolution)
    out = _limit_violations(robot, q, None)
    if constrained:
        out += _tilt_violations(UprightAxis(robot, frame, axis), q, tolerance, None)[0]
    if collisions:
        out += _collision_violations(world, q, None, resolution)
    return out


def trajectory_derivatives(traj: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity, acceleration and jerk by finite differences of the sampled positions,
    as a controller that receives only positions at the control rate would see them."""
    q, dt = traj.positions, traj.dt
    vel = np.diff(q, axis=0) / dt
    acc = np.diff(q, 2, axis=0) / dt**2
    jerk = np.diff(q, 3, axis=0) / dt**3
    return vel, acc, jerk


def check_trajectory(
    robot,
    world,
    traj: Trajectory,
    constrained: bool,
    tolerance: float = 0.1,
    *,
    frame: str = VESSEL_FRAME,
    axis=VESSEL_AXIS_IN_TCP,
    scale=None,
) -> list[Violation]:
    """Every sample of a timed trajectory: limits (position, and velocity, acceleration and
    jerk scaled by ``scale`` or the trajectory's own ``meta["limit_scale"]``, else the full
    limits), tilt when ``constrained``, collisions at :data:`PATH_RESOLUTION_RAD` spacing."""
    if list(traj.joint_names) != list(robot.joint_names):
        return [
            Violation(
                "joint_names",
                0,
                0.0,
                0.0,
                0.0,
                f"trajectory is for joints {traj.joint_names}, robot has {robot.joint_names}",
            )
        ]
    if scale is None and "limit_scale" in traj.meta:
        scale = LimitScale(*traj.meta["limit_scale"])
    limits = as_scale(scale if scale is not None else 1.0)
    q, dt = traj.positions, traj.dt
    out = _limit_violations(robot, q, dt)
    if len(q) >= 4:
        vel, acc, jerk = trajectory_derivatives(traj)
        for kind, values, lim in (
            ("velocity_limit", vel, np.asarray(robot.velocity_limits) * limits.velocity),
            ("acceleration_limit", acc, np.asarray(robot.acceleration_limits) * limits.acceleration),
            ("jerk_limit", jerk, np.asarray(robot.jerk_limits) * limits.jerk),
        ):
            ratio = (np.abs(values) / lim).max(axis=1)
            out += _first(kind, ratio, LIMIT_SLACK, "fraction of the limit", dt)
    if constrained:
        out += _tilt_violations(UprightAxis(robot, frame, axis), q, tolerance, dt)[0]
    out += _collision_violations(world, q, dt)
    return out


def max_tilt(robot, traj_or_path, frame: str = VESSEL_FRAME, axis=VESSEL_AXIS_IN_TCP) -> float:
    """Largest tilt (rad) of the carried vessel over a trajectory's samples or a path."""
    q = traj_or_path.positions if isinstance(traj_or_path, Trajectory) else np.asarray(traj_or_path)
    return _tilt_violations(UprightAxis(robot, frame, axis), q, np.inf, None)[1]
