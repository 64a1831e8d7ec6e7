"""Solubility curves: the van 't Hoff fit of a campaign's points, with its uncertainty.

For an ideal solution ln x = -dH/(R T) + dS/R, with x the solute's mole fraction in the
saturated solution: a straight line in 1/T. The points (solubility in g per 100 g water,
as measured, at the measured temperature) are put on the anhydrous basis per 100 g of
total water (a hydrate's water joins the solvent) and into mole fractions; the line is
fitted by weighted least squares (weights from the scatter over seeds where a point has
replicates), and its covariance gives the curve's standard uncertainty at any
temperature. The curve comes back in the measured basis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from chembt.chemistry import canonical_name, hydrate_per_free_water, substance

R_J_PER_MOL_K = 8.314462618
KELVIN = 273.15
WATER_G_PER_MOL = 18.015
# anhydrous molar masses (g/mol; IUPAC atomic weights): what the mole fraction counts
MOLAR_MASS_G_PER_MOL = {"nacl": 58.44, "sucrose": 342.30, "alum": 258.21, "kno3": 101.10}


def mole_fraction(solute: str, g_per_100g: float) -> float:
    """Mole fraction of ``solute`` at ``g_per_100g`` (the handled basis: a hydrate per 100 g of free water)."""
    s = substance(solute)
    f = s.hydrate_factor
    anhydrous = 100.0 * g_per_100g / (f * 100.0 + (f - 1.0) * g_per_100g)  # per 100 g of total water
    n_solute = anhydrous / MOLAR_MASS_G_PER_MOL[s.name]
    return n_solute / (n_solute + 100.0 / WATER_G_PER_MOL)


def from_mole_fraction(solute: str, x: float) -> float:
    """The inverse of :func:`mole_fraction`: g per 100 g water on the handled basis."""
    s = substance(solute)
    anhydrous = 100.0 * x / (1.0 - x) * MOLAR_MASS_G_PER_MOL[s.name] / WATER_G_PER_MOL
    return hydrate_per_free_water(anhydrous, s.hydrate_factor)


@dataclass
class Point:
    temperature_c: float
    solubility_g_per_100g: float  # mean over the seeds
    std_g_per_100g: float  # their standard deviation (0 with one seed)
    n: int
    truth_g_per_100g: float | None = None  # the simulator's solubility at the point's true temperature

    @property
    def error_pct(self) -> float | None:
        if not self.truth_g_per_100g:
            return None
        return 100.0 * abs(self.solubility_g_per_100g - self.truth_g_per_100g) / self.truth_g_per_100g


@dataclass
class VantHoff:
    """ln x = a + b / T (T in K), with the covariance of (a, b)."""

    solute: str
    a: float
    b: float
    cov: np.ndarray | None  # None when the points leave no degree of freedom
    points: list[Point]

    @property
    def enthalpy_kj_per_mol(self) -> float:
        return -R_J_PER_MOL_K * self.b / 1000.0

    @property
    def enthalpy_sd_kj_per_mol(self) -> float | None:
        return None if self.cov is None else R_J_PER_MOL_K * math.sqrt(self.cov[1, 1]) / 1000.0

    def curve(self, temperature_c) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(solubility, low, high) in g per 100 g water at each temperature: the fit and one standard uncertainty."""
        t = 1.0 / (np.atleast_1d(np.asarray(temperature_c, float)) + KELVIN)
        ln_x = self.a + self.b * t
        sd = (
            np.zeros_like(ln_x)
            if self.cov is None
            else np.sqrt(self.cov[0, 0] + 2 * t * self.cov[0, 1] + t * t * self.cov[1, 1])
        )
        back = np.vectorize(lambda v: from_mole_fraction(self.solute, math.exp(v)))
        return back(ln_x), back(ln_x - sd), back(ln_x + sd)

    def as_json(self) -> dict:
        temps = [p.temperature_c for p in self.points]
        grid = np.linspace(min(temps), max(temps), 6) if temps else np.array([])
        s, lo, hi = self.curve(grid) if len(grid) else (np.array([]), np.array([]), np.array([]))
        return {
            "solute": self.solute,
            "ln_x": f"{self.a:.4f} + ({self.b:.1f} K) / T",
            "a": self.a,
            "b_k": self.b,
            "cov": None if self.cov is None else self.cov.tolist(),
            "enthalpy_kj_per_mol": round(self.enthalpy_kj_per_mol, 2),
            "enthalpy_sd_kj_per_mol": None
            if self.enthalpy_sd_kj_per_mol is None
            else round(self.enthalpy_sd_kj_per_mol, 2),
            "points": [
                {
                    "temperature_c": round(p.temperature_c, 2),
                    "solubility_g_per_100g": round(p.solubility_g_per_100g, 3),
                    "std_g_per_100g": round(p.std_g_per_100g, 3),
                    "n": p.n,
                    "truth_g_per_100g": None if p.truth_g_per_100g is None else round(p.truth_g_per_100g, 3),
                    "error_pct": None if p.error_pct is None else round(p.error_pct, 3),
                }
                for p in self.points
            ],
            "curve": [
                {
                    "temperature_c": round(float(t), 1),
                    "solubility_g_per_100g": round(float(v), 3),
                    "low": round(float(a), 3),
                    "high": round(float(b), 3),
                }
                for t, v, a, b in zip(grid, s, lo, hi)
            ],
        }


def fit_van_t_hoff(solute: str, points: list[Point]) -> VantHoff:
    """The weighted least-squares line through the points' (1/T, ln x); at least two temperatures."""
    solute = canonical_name(solute)
    if len({round(p.temperature_c, 3) for p in points}) < 2:
        raise ValueError(f"{solute}: a van 't Hoff fit needs points at two temperatures at least")
    t_inv = np.array([1.0 / (p.temperature_c + KELVIN) for p in points])
    ln_x = np.array([math.log(mole_fraction(solute, p.solubility_g_per_100g)) for p in points])
    # the standard error of each point's ln x from its scatter over seeds; points without replicates share the others' mean
    rel = [
        p.std_g_per_100g / p.solubility_g_per_100g / math.sqrt(p.n) for p in points if p.n > 1 and p.std_g_per_100g > 0
    ]
    default = float(np.mean(rel)) if rel else 1.0
    sigma = np.array(
        [
            (p.std_g_per_100g / p.solubility_g_per_100g / math.sqrt(p.n))
            if (p.n > 1 and p.std_g_per_100g > 0)
            else default
            for p in points
        ]
    )
    w = 1.0 / sigma**2
    X = np.column_stack([np.ones_like(t_inv), t_inv])
    XtW = X.T * w
    normal = XtW @ X
    a, b = np.linalg.solve(normal, XtW @ ln_x)
    dof = len(points) - 2
    cov = None
    if dof > 0:
        residual = ln_x - (a + b * t_inv)
        scale = float(residual @ (w * residual)) / dof  # the scatter about the line, not only the seeds'
        cov = np.linalg.inv(normal) * max(scale, 1e-30)
    return VantHoff(solute, float(a), float(b), cov, points)


def points_from_rows(rows: list[dict]) -> dict[str, list[Point]]:
    """The curve points per solute: each (experiment, parameters) cell's runs that gave a solubility, averaged."""
    cells: dict[tuple, list[dict]] = {}
    for row in rows:
        if (
            row.get("solubility_g_per_100g") in (None, "")
            or not row.get("solute")
            or row.get("fault")
            or row.get("ok") in (False, "False")
        ):
            continue
        key = (row["solute"], row["experiment"], str(sorted((row.get("parameters") or {}).items())))
        cells.setdefault(key, []).append(row)
    out: dict[str, list[Point]] = {}
    for (solute, _, _), sel in cells.items():
        values = np.array([float(r["solubility_g_per_100g"]) for r in sel])
        temps = np.array([float(r["temperature_c"]) for r in sel])
        truths = [float(r["truth_g_per_100g"]) for r in sel if r.get("truth_g_per_100g") not in (None, "")]
        out.setdefault(solute, []).append(
            Point(
                float(temps.mean()),
                float(values.mean()),
                float(values.std(ddof=1)) if len(values) > 1 else 0.0,
                len(values),
                float(np.mean(truths)) if truths else None,
            )
        )
    for pts in out.values():
        pts.sort(key=lambda p: p.temperature_c)
    return out


def fit_rows(rows: list[dict]) -> dict[str, VantHoff]:
    """A van 't Hoff fit per solute measured at two temperatures or more."""
    fits = {}
    for solute, pts in points_from_rows(rows).items():
        if len({round(p.temperature_c) for p in pts}) >= 2 and solute in MOLAR_MASS_G_PER_MOL:
            fits[solute] = fit_van_t_hoff(solute, pts)
    return fits
