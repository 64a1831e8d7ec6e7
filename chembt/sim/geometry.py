"""The free surface in a tilted cylindrical vessel: how much it holds, where its surface meets the lip.

Vessel frame: bottom centre at the origin, z along the vessel's axis, inner radius r, the
rim at height H. A plane surface (a liquid's, or a granular bed's) is described by its
height z0 on the axis and its slope t = tan(angle between the surface and the vessel's
cross-section), rising towards the direction ``d`` (a unit vector in the vessel's xy
plane): z(x) = z0 + t x along d. The volume under it inside the cylinder is

    V(z0, t) = integral over the disk of max(0, z0 + t x) dA
             = F(r) - F(a),  F(x) = z0 (x w + r^2 asin(x/r)) - (2/3) t w^3,  w = sqrt(r^2 - x^2),

with a = max(-r, -z0/t) where the surface meets the bottom. :func:`surface_height` inverts
it (closed form while the whole bottom is covered, safeguarded Newton otherwise: dV/dz0 is
the wetted area of the bottom).
"""

from __future__ import annotations

import math

import numpy as np


def volume_below(z0: float, t: float, r: float) -> float:
    """Volume (m^3) under the plane z = z0 + t x in a cylinder of radius r (above its bottom)."""
    t = abs(t)
    if t < 1e-12:
        return math.pi * r * r * max(z0, 0.0)
    if z0 >= t * r:
        return math.pi * r * r * z0
    a = -z0 / t
    if a >= r:
        return 0.0
    a = max(a, -r)

    def F(x: float) -> float:
        w = math.sqrt(max(r * r - x * x, 0.0))
        return z0 * (x * w + r * r * math.asin(max(-1.0, min(1.0, x / r)))) - (2.0 / 3.0) * t * w**3

    return F(r) - F(a)


def surface_height(volume: float, t: float, r: float) -> float:
    """z0 such that volume_below(z0, t, r) == volume."""
    t = abs(t)
    if volume <= 0.0:
        return -t * r
    full = volume / (math.pi * r * r)
    if full >= t * r:
        return full
    # safeguarded Newton: dV/dz0 is the wetted part of the bottom, the disk beyond x = -z0/t
    lo, hi = -t * r, t * r
    z = 0.0
    tolerance = 1e-12 * max(volume, 1e-9)
    for _ in range(60):
        f = volume_below(z, t, r) - volume
        if abs(f) <= tolerance:
            return z
        if f < 0:
            lo = z
        else:
            hi = z
        a = max(-r, min(r, -z / t))
        area = r * r * math.acos(a / r) - a * math.sqrt(max(r * r - a * a, 0.0))
        step = z - f / area if area > 1e-15 else 0.5 * (lo + hi)
        z = step if lo < step < hi else 0.5 * (lo + hi)
        if hi - lo < 1e-13:
            break
    return z


def tilt_of(normal_in_vessel: np.ndarray) -> tuple[float, np.ndarray]:
    """Slope t and rising direction d (unit, vessel xy) of a surface with the given unit normal.

    The surface rises (relative to the vessel) towards -normal_xy: a vessel tipped towards
    its +x side has the world's up pointing to -x in its frame, so its liquid climbs the +x
    wall, where the pour leaves.
    """
    n = np.asarray(normal_in_vessel, dtype=float)
    nxy = math.hypot(n[0], n[1])
    if nxy < 1e-12:
        return 0.0, np.array([1.0, 0.0])
    nz = max(n[2], 1e-6)
    return nxy / nz, np.array([-n[0] / nxy, -n[1] / nxy])


def wet_half_angle(z0: float, t: float, r: float, crest: float) -> float:
    """Half the angle of rim arc (around d) over which the surface stands above the crest height."""
    if t < 1e-12:
        return math.pi if z0 > crest else 0.0
    c = (crest - z0) / (t * r)
    if c >= 1.0:
        return 0.0
    if c <= -1.0:
        return math.pi
    return math.acos(c)
