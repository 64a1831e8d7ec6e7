"""Time a planned joint path with Ruckig so that the arm follows the path exactly.

Why not Ruckig on the joints directly: the community Ruckig cannot pass intermediate
waypoints offline, and chaining point-to-point segments lets the arm leave the path
between waypoints, which breaks the upright constraint of a carried vessel. Instead the
path's states are deduplicated, fitted by a C2 cubic spline q(s) over their arc length s,
and a one-degree-of-freedom Ruckig problem is solved on s. Its limits on s', s'' and s'''
come from the joint velocity, acceleration and jerk limits and the spline's derivatives
(chain rule), so every joint stays within its limits while q(s(t)) stays on the path up to
the spline's own error (a fraction of the planner's state spacing).

The path is cut at its sharp bends into sections; each section gets the limits its own
curvature allows, and neighbouring sections meet at the slower one's speed, so that one
tight corner does not slow down the whole move.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig
from ruckig import Trajectory as RuckigTrajectory

from chembt import effort
from chembt.motion.trajectory import Trajectory

CONTROL_DT = 0.001
"""The Franka control period (facts.md: 1 ms): every timed trajectory is sampled at it."""


@dataclass(frozen=True)
class LimitScale:
    """Fractions of the arm's velocity, acceleration and jerk limits a move may use."""

    velocity: float
    acceleration: float
    jerk: float

    def __post_init__(self) -> None:
        for name in ("velocity", "acceleration", "jerk"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ValueError(f"LimitScale.{name} must be in (0, 1], got {value}")


FREE_SCALE = LimitScale(velocity=0.5, acceleration=0.25, jerk=0.25)
"""Empty gripper or a solid: half speed and, as MoveIt's Panda configuration does, a
quarter of libfranka's accelerations (the full ones trip the robot's reflexes)."""

LIQUID_SCALE = LimitScale(velocity=0.25, acceleration=0.05, jerk=0.05)
"""Carrying liquid. The free surface of a liquid accelerated sideways by a tilts by
atan(a / g). 5 % of the joint accelerations is 0.4-1.0 rad/s^2; at the Panda's reach
(about 0.8 m from a joint to the vessel) that is at most about 0.8 m/s^2, a surface tilt of
about 0.08 rad, inside the 0.1 rad the vessel itself may tilt: slow enough not to slosh
over the lip of a beaker that is not filled to the brim."""


def as_scale(scale: float | LimitScale | None, carrying_liquid: bool = False) -> LimitScale:
    """A LimitScale from a number (one factor for all three), a LimitScale, or the default."""
    if scale is None:
        return LIQUID_SCALE if carrying_liquid else FREE_SCALE
    if isinstance(scale, LimitScale):
        return scale
    return LimitScale(float(scale), float(scale), float(scale))


MIN_KNOT_SPACING_RAD = 1e-4
"""States closer than this are merged before the spline is fitted: nearly coincident knots
make a chord-length spline's derivatives, and so the admissible speed, blow up."""


class TimingError(RuntimeError):
    """The path cannot be timed (Ruckig failed or the limits leave no motion)."""


def deduplicate(path: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Drop consecutive states closer than eps: OMPL's interpolate() can leave repeats."""
    path = np.asarray(path, dtype=float)
    if len(path) == 0:
        raise TimingError("empty path")
    keep = [0]
    for i in range(1, len(path)):
        if np.linalg.norm(path[i] - path[keep[-1]]) > eps:
            keep.append(i)
    if keep[-1] != len(path) - 1 and len(keep) > 1 and np.linalg.norm(path[-1] - path[keep[-1]]) > 1e-12:
        keep[-1] = len(path) - 1  # the path must still end exactly where it ended
    return path[keep]


def densify(path: np.ndarray, max_step: float) -> np.ndarray:
    """Insert states on straight joint-space segments so no step exceeds max_step (rad)."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / max_step)))
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
    return np.asarray(out)


class NaturalCubicSpline:
    """The C2 cubic spline through knots (x, y) with zero second derivative at both ends, and its derivatives.

    What scipy.interpolate.CubicSpline(x, y, axis=0, bc_type="natural") computes (the same
    function, to rounding), written out because importing scipy.interpolate costs every
    ``chembt plan`` about half a second of CPU, a fifth of the whole command; the moment
    equations are tridiagonal, solved here by the Thomas algorithm over all joints at once.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if x.ndim != 1 or len(x) < 2 or len(y) != len(x) or np.any(np.diff(x) <= 0):
            raise ValueError("a spline needs two or more knots at strictly increasing x, one y row each")
        h = np.diff(x)
        slope = np.diff(y, axis=0) / h[:, None]
        m = np.zeros_like(y)  # second derivatives at the knots; natural ends: 0
        n = len(x)
        if n > 2:  # h[i-1] m[i-1] + 2 (h[i-1] + h[i]) m[i] + h[i] m[i+1] = 6 (slope[i] - slope[i-1])
            rhs = 6.0 * np.diff(slope, axis=0)
            diag = 2.0 * (h[:-1] + h[1:])
            c = np.empty(n - 2)
            d = np.empty_like(rhs)
            c[0], d[0] = h[1] / diag[0], rhs[0] / diag[0]
            for i in range(1, n - 2):
                denom = diag[i] - h[i] * c[i - 1]
                c[i] = h[i + 1] / denom
                d[i] = (rhs[i] - h[i] * d[i - 1]) / denom
            m[n - 2] = d[n - 3]
            for i in range(n - 4, -1, -1):
                m[i + 1] = d[i] - c[i] * m[i + 2]
        self.x = x
        # per interval: y = a + t (b + t (c + t d)), t = x - x_i
        self.coef = (
            y[:-1],
            slope - h[:, None] * (2.0 * m[:-1] + m[1:]) / 6.0,
            m[:-1] / 2.0,
            np.diff(m, axis=0) / (6.0 * h[:, None]),
        )

    def __call__(self, xq, nu: int = 0) -> np.ndarray:
        """The spline's ``nu``-th derivative (0-3) at ``xq``; beyond the knots, the end pieces extended."""
        xq = np.asarray(xq, dtype=float)
        i = np.clip(np.searchsorted(self.x, xq, side="right") - 1, 0, len(self.x) - 2)
        t = (xq - self.x[i])[:, None]
        a, b, c, d = (k[i] for k in self.coef)
        if nu == 0:
            return a + t * (b + t * (c + t * d))
        if nu == 1:
            return b + t * (2.0 * c + 3.0 * t * d)
        if nu == 2:
            return 2.0 * c + 6.0 * t * d
        if nu == 3:
            return 6.0 * d
        raise ValueError(f"derivative order {nu}: a cubic has 0 to 3")


def _section_limits(d1, d2, d3, v, a, j):
    """Largest (s', s'', s''') bounds that keep every joint within (v, a, j).

    With q' = dq/ds etc.: qdot = q' sd, qddot = q'' sd^2 + q' sdd,
    qdddot = q''' sd^3 + 3 q'' sd sdd + q' sddd. Half the acceleration budget goes to the
    curvature term q'' sd^2 and half to the tangential term, and likewise for jerk.
    """
    d1 = np.max(np.abs(d1), axis=0) + 1e-12
    d2 = np.max(np.abs(d2), axis=0) + 1e-12
    d3 = np.max(np.abs(d3), axis=0) + 1e-12
    vel = float(np.min(v / d1))
    vel = min(vel, float(np.min(np.sqrt(0.5 * a / d2))))
    vel = min(vel, float(np.min(np.cbrt(0.25 * j / d3))))
    for _ in range(60):  # the 3 q'' sd sdd term can eat the jerk budget: trade speed for it
        acc = float(np.min((a - d2 * vel**2) / d1))
        jerk = float(np.min((j - d3 * vel**3 - 3.0 * d2 * vel * acc) / d1))
        if jerk <= 0:
            acc *= 0.5
            jerk = float(np.min((j - d3 * vel**3 - 3.0 * d2 * vel * acc) / d1))
        if acc > 0 and jerk > 0:
            break
        vel *= 0.7
    if min(vel, acc, jerk) <= 0:
        raise TimingError("the path's curvature leaves no admissible speed")
    return vel, acc, jerk


def _sections(knots: np.ndarray, speed_bound: np.ndarray, min_length: float) -> list[tuple[int, int]]:
    """Runs of knot intervals whose local speed bound is within the same factor-2 band.

    Runs shorter than ``min_length`` (rad of arc) join the neighbour closest in speed, so each
    section is long enough for Ruckig to change speed inside it.
    """
    level = np.floor(np.log2(np.maximum(speed_bound[:-1], 1e-9))).astype(int)
    runs: list[list[int]] = []  # [first interval, last interval + 1, level]
    for i, lvl in enumerate(level):
        if runs and runs[-1][2] == lvl:
            runs[-1][1] = i + 1
        else:
            runs.append([i, i + 1, lvl])
    while len(runs) > 1:
        lengths = [knots[r[1]] - knots[r[0]] for r in runs]
        k = int(np.argmin(lengths))
        if lengths[k] >= min_length:
            break
        # join the neighbour of the closest speed band (a slow corner gathers its
        # slowish flanks instead of dragging a long fast stretch down to its speed)
        gaps = {}
        if k > 0:
            gaps[k - 1] = (abs(runs[k - 1][2] - runs[k][2]), lengths[k - 1])
        if k + 1 < len(runs):
            gaps[k + 1] = (abs(runs[k + 1][2] - runs[k][2]), lengths[k + 1])
        into = min(gaps, key=gaps.get)
        lo, hi = min(runs[k][0], runs[into][0]), max(runs[k][1], runs[into][1])
        runs[into] = [lo, hi, min(runs[k][2], runs[into][2])]
        del runs[k]
    return [(r[0], r[1]) for r in runs]


def _ruckig_section(length: float, v0: float, v1: float, vel: float, acc: float, jerk: float):
    inp = InputParameter(1)
    inp.current_position = [0.0]
    inp.current_velocity = [v0]
    inp.current_acceleration = [0.0]
    inp.target_position = [length]
    inp.target_velocity = [v1]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [vel]
    inp.max_acceleration = [acc]
    inp.max_jerk = [jerk]
    traj = RuckigTrajectory(1)
    result = Ruckig(1).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise TimingError(f"Ruckig: {result}")
    lo, hi = traj.position_extrema[0].min, traj.position_extrema[0].max
    if lo < -1e-9 or hi > length + 1e-9:
        return None  # the section is too short to change speed without leaving it
    return traj


def time_path(
    robot,
    path,
    scale: float | LimitScale | None = None,
    dt: float = CONTROL_DT,
    *,
    carrying_liquid: bool = False,
    meta: dict | None = None,
) -> Trajectory:
    """A Trajectory that follows ``path`` (states in robot.joint_names order) exactly.

    ``scale``: fractions of the arm's limits (a LimitScale or one number); None picks
    LIQUID_SCALE when ``carrying_liquid`` and FREE_SCALE otherwise. Raises TimingError.
    """
    limits = as_scale(scale, carrying_liquid)
    v = np.asarray(robot.velocity_limits, dtype=float) * limits.velocity
    a = np.asarray(robot.acceleration_limits, dtype=float) * limits.acceleration
    j = np.asarray(robot.jerk_limits, dtype=float) * limits.jerk
    q = deduplicate(np.asarray(path, dtype=float), MIN_KNOT_SPACING_RAD)
    info = dict(meta or {})
    info.update({"timing": "ruckig-arc-length", "limit_scale": [limits.velocity, limits.acceleration, limits.jerk]})
    if len(q) == 1:
        return Trajectory(list(robot.joint_names), dt, q.copy(), np.zeros_like(q), info)
    if len(q) == 2:  # a straight segment still needs knots for a well-behaved spline
        q = densify(q, 0.02)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    spline = NaturalCubicSpline(s, q)

    # The local speed each knot interval allows, sampled finely inside the interval.
    fine = np.linspace(0.0, 1.0, 5)
    grid = (s[:-1, None] + np.diff(s)[:, None] * fine[None, :]).ravel()
    d1 = spline(grid, 1).reshape(len(s) - 1, len(fine), -1)
    d2 = spline(grid, 2).reshape(len(s) - 1, len(fine), -1)
    d3 = spline(0.5 * (s[:-1] + s[1:]), 3).reshape(len(s) - 1, 1, -1)
    local = np.array([_section_limits(d1[i], d2[i], d3[i], v, a, j)[0] for i in range(len(s) - 1)])
    local = np.append(local, local[-1])  # one per knot

    length = float(s[-1])
    sections = _sections(s, local, min_length=1e-3)
    limits_per = []
    for i0, i1 in sections:
        sl = slice(i0, i1)
        limits_per.append(
            _section_limits(
                d1[sl].reshape(-1, q.shape[1]), d2[sl].reshape(-1, q.shape[1]), d3[sl].reshape(-1, q.shape[1]), v, a, j
            )
        )
    pieces = _time_sections(s, sections, limits_per)
    if pieces is None:  # chaining failed: one section with the whole path's limits
        whole = _section_limits(
            d1.reshape(-1, q.shape[1]), d2.reshape(-1, q.shape[1]), d3.reshape(-1, q.shape[1]), v, a, j
        )
        traj = _ruckig_section(length, 0.0, 0.0, *whole)
        if traj is None:
            raise TimingError("Ruckig left the path")
        pieces = [(0.0, traj)]

    total = sum(p[1].duration for p in pieces)
    n = int(np.ceil(total / dt - 1e-9)) + 1
    effort.charge("timing", n)  # planning effort (chembt.effort): one unit per control-rate sample
    times = np.arange(n) * dt
    s_t = np.empty(n)
    sd_t = np.empty(n)
    starts = np.cumsum([0.0] + [p[1].duration for p in pieces])
    k = 0
    for i, t in enumerate(times):
        while k < len(pieces) - 1 and t > starts[k + 1]:
            k += 1
        offset, traj = pieces[k]
        pos, vel, _ = traj.at_time(min(t - starts[k], traj.duration))
        s_t[i] = offset + pos[0]
        sd_t[i] = vel[0]
    s_t = np.clip(s_t, 0.0, length)
    s_t[-1] = length
    sd_t[-1] = 0.0
    positions = spline(s_t)
    positions[0] = q[0]
    positions[-1] = q[-1]
    velocities = spline(s_t, 1) * sd_t[:, None]
    info["duration_s"] = float(times[-1])
    info["sections"] = len(pieces)
    return Trajectory(list(robot.joint_names), dt, positions, velocities, info)


def _time_sections(s, sections, limits_per):
    """Chain one Ruckig profile per section, meeting at speeds every section can reach.

    A boundary's speed is at most the slower neighbour's bound; a backward and a forward
    pass then lower it to what half of each section's acceleration can change within the
    section's length (the other half is the margin a jerk-limited ramp needs).
    """
    n = len(sections)
    lengths = [float(s[i1] - s[i0]) for i0, i1 in sections]
    boundary = [0.0] + [0.9 * min(limits_per[k][0], limits_per[k + 1][0]) for k in range(n - 1)] + [0.0]
    for factor in (0.5, 0.25, 0.1):
        for k in range(n - 1, -1, -1):  # braking into the next boundary
            boundary[k] = min(boundary[k], np.sqrt(boundary[k + 1] ** 2 + 2 * factor * limits_per[k][1] * lengths[k]))
        for k in range(n):  # speeding up from the previous boundary
            boundary[k + 1] = min(
                boundary[k + 1], np.sqrt(boundary[k] ** 2 + 2 * factor * limits_per[k][1] * lengths[k])
            )
        pieces = []
        for k, (i0, _i1) in enumerate(sections):
            traj = _ruckig_section(lengths[k], boundary[k], boundary[k + 1], *limits_per[k])
            if traj is None:
                break
            pieces.append((float(s[i0]), traj))
        else:
            return pieces
    return None
