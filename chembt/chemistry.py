"""Substances the lab handles: densities, granular properties and solubility against temperature.

Shared by the simulator (dissolution, pouring), the skills (converting volumes and masses)
and the evaluation tools (literature values), so everyone uses one table.

Solubility figures are those of shared/reference/facts.md, in g of solute per 100 g of
water. The *basis* matters for a hydrate: potassium alum is handled as the 12-hydrate
KAl(SO4)2·12H2O, and the paper reports its solubility as grams of hydrate per 100 g of
*free* (added) water. The anhydrous table is the primary data; the hydrate figures are
derived from it (hydrate = 1.8372 x anhydrous, and the hydrate's water joins the solvent),
which reproduces facts.md's hydrate column. Two bases:

* ``"handled"``: the substance as it is weighed out in the lab (alum: the 12-hydrate) per
  100 g of free water added; what a solubility experiment measures;
* ``"anhydrous"``: the anhydrous salt per 100 g of total water; what handbooks tabulate.

For NaCl and sucrose the two are the same. Between tabulated temperatures solubility is
interpolated linearly in log(solubility), which follows the near-exponential alum curve
and is within 0.5 % of the handbook's sucrose values at 10 °C steps.

Granular properties (bulk density, angle of repose, grain size) are typical values for
table salt, granulated sugar and alum crystals (not from facts.md; the simulator
randomises around them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from chembt.errors import InputError

WATER_DENSITY_G_PER_ML = 0.9982  # at 20 °C
WATER_HEAT_CAPACITY_J_PER_G_K = 4.18
ALUM_HYDRATE_FACTOR = 1.8372  # M(KAl(SO4)2·12H2O) / M(KAl(SO4)2) = 474.39 / 258.21

BASES = ("handled", "anhydrous")


@dataclass(frozen=True)
class Substance:
    """One substance: how it behaves in a vessel and, for a solute, how much water dissolves it."""

    name: str
    phase: str  # "liquid" or "solid"
    density_g_per_ml: float  # liquid density, or the solid's true (particle) density
    heat_capacity_j_per_g_k: float
    aliases: tuple[str, ...] = ()
    bulk_density_g_per_ml: float | None = None  # poured granular solid
    angle_of_repose_deg: float | None = None
    grain_diameter_m: float | None = None
    hydrate_factor: float = 1.0  # handled mass / anhydrous mass
    # (temperature °C, g anhydrous per 100 g water), increasing temperatures
    solubility_table: tuple[tuple[float, float], ...] = field(default=())

    @property
    def is_solute(self) -> bool:
        return bool(self.solubility_table)


SUBSTANCES: dict[str, Substance] = {
    s.name: s
    for s in (
        Substance(
            "water",
            "liquid",
            WATER_DENSITY_G_PER_ML,
            WATER_HEAT_CAPACITY_J_PER_G_K,
            ("h2o", "deionised water", "distilled water"),
        ),
        Substance(
            "nacl",
            "solid",
            2.165,
            0.88,
            ("sodium chloride", "salt", "table salt"),
            bulk_density_g_per_ml=1.20,
            angle_of_repose_deg=32.0,
            grain_diameter_m=0.4e-3,
            solubility_table=((0, 35.67), (20, 35.94), (40, 36.46), (60, 37.16), (80, 38.18), (100, 39.12)),
        ),
        Substance(
            "sucrose",
            "solid",
            1.587,
            1.25,
            ("sugar", "saccharose"),
            bulk_density_g_per_ml=0.85,
            angle_of_repose_deg=35.0,
            grain_diameter_m=0.6e-3,
            solubility_table=((0, 179.2), (20, 203.9), (40, 238.1), (60, 287.3), (80, 362.1), (100, 487.2)),
        ),
        Substance(
            "alum",
            "solid",
            1.725,
            1.37,
            ("potassium alum", "potash alum", "kal(so4)2·12h2o", "potassium aluminium sulfate"),
            bulk_density_g_per_ml=0.95,
            angle_of_repose_deg=38.0,
            grain_diameter_m=0.5e-3,
            hydrate_factor=ALUM_HYDRATE_FACTOR,
            solubility_table=((0, 2.96), (20, 6.01), (40, 13.6), (60, 33.3), (80, 72.0), (90, 109.0)),
        ),
        Substance(  # CRC Handbook of Chemistry and Physics, "Aqueous solubility of inorganic compounds at various
            # temperatures": mass % 12.0, 17.6, 24.2, 31.3, 39.0, 46.2, 52.2, 57.7, 62.8, 67.4, 70.8 at 0-100 °C,
            # converted as 100 w/(100-w); typical granular values for its crystals (not from facts.md)
            "kno3",
            "solid",
            2.109,
            0.95,
            ("potassium nitrate", "saltpetre", "saltpeter"),
            bulk_density_g_per_ml=1.10,
            angle_of_repose_deg=34.0,
            grain_diameter_m=0.5e-3,
            solubility_table=(
                (0, 13.64),
                (10, 21.36),
                (20, 31.93),
                (30, 45.56),
                (40, 63.93),
                (50, 85.87),
                (60, 109.2),
                (70, 136.4),
                (80, 168.8),
                (90, 206.7),
                (100, 242.5),
            ),
        ),
    )
}

_ALIASES = {alias.lower(): s.name for s in SUBSTANCES.values() for alias in (s.name, *s.aliases)}


def substance(name: str) -> Substance:
    """The substance called ``name`` (case-insensitive; aliases such as "sodium chloride")."""
    key = _ALIASES.get(str(name).strip().lower())
    if key is None:
        raise InputError(f"unknown substance {name!r}: known are {', '.join(sorted(SUBSTANCES))}")
    return SUBSTANCES[key]


def canonical_name(name: str) -> str:
    return substance(name).name


def _anhydrous_solubility(s: Substance, temperature_c: float) -> float:
    table = s.solubility_table
    if not table:
        raise InputError(f"{s.name} is not a solute: it has no solubility table")
    t_lo, t_hi = table[0][0], table[-1][0]
    if not t_lo <= temperature_c <= t_hi:
        raise InputError(
            f"{s.name}: solubility is tabulated from {t_lo:g} to {t_hi:g} °C, asked at {temperature_c:g} °C"
        )
    for (t0, s0), (t1, s1) in zip(table, table[1:]):
        if temperature_c <= t1:
            a = (temperature_c - t0) / (t1 - t0)
            return math.exp((1 - a) * math.log(s0) + a * math.log(s1))
    return table[-1][1]


def hydrate_per_free_water(anhydrous_g_per_100g_water: float, hydrate_factor: float) -> float:
    """Convert S (anhydrous per 100 g total water) to hydrate per 100 g free water.

    A hydrate mass H holds A = H/f anhydrous salt and H - A water, so
    A / (100 + H - A) = S / 100 gives A = 100 S / (100 - (f - 1) S) and H = f A.
    """
    S = anhydrous_g_per_100g_water
    if hydrate_factor == 1.0:
        return S
    denominator = 100.0 - (hydrate_factor - 1.0) * S
    if denominator <= 0:
        return math.inf  # the hydrate melts in its own water of crystallisation
    return hydrate_factor * 100.0 * S / denominator


def solubility_g_per_100g(name: str, temperature_c: float, basis: str = "handled") -> float:
    """Grams of solute per 100 g of water at ``temperature_c``, on ``basis`` (see module doc)."""
    if basis not in BASES:
        raise ValueError(f"basis must be one of {BASES}, got {basis!r}")
    s = substance(name)
    anhydrous = _anhydrous_solubility(s, float(temperature_c))
    if basis == "anhydrous":
        return anhydrous
    return hydrate_per_free_water(anhydrous, s.hydrate_factor)


def saturation_mass_g(name: str, free_water_g: float, temperature_c: float) -> float:
    """How many grams of the substance, as handled, ``free_water_g`` of water dissolves at most."""
    return solubility_g_per_100g(name, temperature_c, "handled") * max(free_water_g, 0.0) / 100.0


def liquid_density(name: str) -> float:
    s = substance(name)
    if s.phase != "liquid":
        raise InputError(f"{s.name} is not a liquid")
    return s.density_g_per_ml
