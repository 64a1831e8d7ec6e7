"""How much a tilted cylindrical vessel keeps: the pouring controllers' feed-forward model.

A liquid (or a granular solid once it avalanches) leaves a tilted vessel until its free
surface passes through the lip; what stays is the part of the cylinder below that plane.
So the mass poured is, to first order, a function of the largest tilt reached, and the
controller can turn "pour Δm more" into "tilt Δθ further" and estimate what has left
the vessel but not yet reached the (late) scale. A granular solid's surface slopes at
its angle of repose, so it keeps what a liquid would keep at ``tilt - repose``.
Geometry only: the real vessel's fill and lip differ, which the controller calibrates
online from the scale (an angle offset).
"""

from __future__ import annotations

import math

import numpy as np

_X = np.linspace(-1.0, 1.0, 401)  # chord positions across the vessel, in radii
_W = 2.0 * np.sqrt(np.clip(1.0 - _X**2, 0.0, None))  # chord width, in radii
_DX = _X[1] - _X[0]


class TiltVolumeModel:
    """Volume kept by an upright cylinder (radius, inner height) tilted by ``tilt`` rad.

    ``fill_ml`` is what it holds upright; ``repose_rad`` the angle of repose (0 for a
    liquid); ``density_g_per_ml`` converts to mass (bulk density for a powder).
    """

    def __init__(
        self, radius_m: float, height_m: float, fill_ml: float, repose_rad: float = 0.0, density_g_per_ml: float = 1.0
    ):
        if radius_m <= 0 or height_m <= 0:
            raise ValueError("vessel radius and height must be positive")
        self.radius_m = float(radius_m)
        self.height_m = float(height_m)
        self.capacity_ml = math.pi * radius_m**2 * height_m * 1e6
        self.fill_ml = float(min(max(fill_ml, 0.0), self.capacity_ml))
        self.repose_rad = float(repose_rad)
        self.density = float(density_g_per_ml)
        self._table_tilt = np.linspace(0.0, math.pi * 0.75, 1500)
        self._table_kept = np.array([self._kept_geometric(t) for t in self._table_tilt])
        self._tilts = self._table_tilt.tolist()  # plain lists: scalar look-ups without numpy overhead
        self._kept = self._table_kept.tolist()
        self._step = self._tilts[1] - self._tilts[0]

    def _kept_geometric(self, effective_tilt: float) -> float:
        """mL below the plane through the lip when the vessel's axis is tilted by ``effective_tilt``."""
        r, h = self.radius_m, self.height_m
        if effective_tilt <= 0.0:
            return self.capacity_ml
        if effective_tilt >= math.pi / 2:
            return 0.0
        # surface height above the bottom at chord position x (lip at x = +r)
        z = h - (1.0 - _X) * r * math.tan(effective_tilt)
        area = np.clip(z, 0.0, h) * _W * r  # m^2 per unit x (in radii)
        return float(np.sum(area) * _DX * r * 1e6)

    def kept_ml(self, tilt: float) -> float:
        """What stays in the vessel at ``tilt`` once the flow has stopped (never above the fill)."""
        effective = tilt - self.repose_rad
        if effective <= 0.0:
            return self.fill_ml
        pos = effective / self._step
        i = int(pos)
        if i >= len(self._kept) - 1:
            return min(self.fill_ml, self._kept[-1])
        frac = pos - i
        kept = self._kept[i] + frac * (self._kept[i + 1] - self._kept[i])
        return min(self.fill_ml, kept)

    def poured_g(self, tilt: float) -> float:
        """Mass that has left the vessel once it has been held at ``tilt`` long enough."""
        return (self.fill_ml - self.kept_ml(tilt)) * self.density

    def onset_tilt(self) -> float:
        """The tilt at which material starts to leave."""
        return self.tilt_for_poured(0.0)

    def tilt_for_poured(self, mass_g: float) -> float:
        """The smallest tilt at which ``mass_g`` has left (the whole table's end when it cannot)."""
        keep = self.fill_ml - max(mass_g, 0.0) / self.density
        kept = np.minimum(self._table_kept, self.fill_ml)
        # kept decreases with tilt: find the first table tilt that keeps less than ``keep``
        idx = int(np.searchsorted(-kept, -keep, side="right"))
        if idx <= 0:
            return float(self._table_tilt[0] + self.repose_rad)
        if idx >= len(kept):
            return float(self._table_tilt[-1] + self.repose_rad)
        k0, k1 = kept[idx - 1], kept[idx]
        t0, t1 = self._table_tilt[idx - 1], self._table_tilt[idx]
        frac = 0.0 if k0 == k1 else (k0 - keep) / (k0 - k1)
        return float(t0 + frac * (t1 - t0) + self.repose_rad)

    def grams_per_rad(self, tilt: float) -> float:
        """d(poured)/d(tilt) at ``tilt``: how much a little more tilt pours."""
        step = 1e-3
        return (self.poured_g(tilt + step) - self.poured_g(tilt - step)) / (2 * step)
