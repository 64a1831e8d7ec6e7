"""What each simulated vessel holds, and how dissolved and undissolved solid exchange.

Liquids are kept by volume (mL), undissolved solid and dissolved solute by mass (g, as
handled: alum as its 12-hydrate), plus one temperature. Pouring a solution carries its
dissolved solute in proportion to the liquid taken. Heat is mixed by heat capacity.

Dissolution (Noyes-Whitney form): dm/dt = k_s (1 + rpm / 250) m_s^(2/3) (1 - m_d / m_sat),
the undissolved mass' surface (m_s^(2/3)) times the distance from saturation, faster with
stirring. Above saturation (after cooling) the excess crystallises back at
dm/dt = -k_c (m_d - m_sat) (1 + m_s^(2/3)), seeded by crystals already there.
m_sat comes from chembt.chemistry at the vessel's temperature.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from chembt.chemistry import saturation_mass_g, substance

DISSOLUTION_K = 0.06  # g^(1/3) / s, unstirred: 10 g of salt in 40 g of water stirred at 400 rpm, 90 % in about 40 s
# how fast each solute dissolves relative to salt (sugar and alum crystals are slower)
RELATIVE_RATE = {"nacl": 1.0, "sucrose": 0.6, "alum": 0.4}
CRYSTALLISATION_K = 0.004  # 1 / s
STIR_REFERENCE_RPM = 250.0


_PROPS: dict[str, tuple[float, float]] = {}


def _props(name: str) -> tuple[float, float]:
    """(density g/mL, heat capacity J/(g K)) of a substance, looked up once (this runs every step)."""
    props = _PROPS.get(name)
    if props is None:
        s = substance(name)
        props = _PROPS[name] = (s.density_g_per_ml, s.heat_capacity_j_per_g_k)
    return props


@dataclass
class Portion:
    """Material in transit (poured, spilled): the same fields as contents, no vessel."""

    liquids: dict[str, float] = field(default_factory=dict)  # mL
    solids: dict[str, float] = field(default_factory=dict)  # g undissolved
    dissolved: dict[str, float] = field(default_factory=dict)  # g
    temperature_c: float = 20.0

    def mass_g(self) -> float:
        total = 0.0
        for n, ml in self.liquids.items():
            total += _props(n)[0] * ml
        for g in self.solids.values():
            total += g
        for g in self.dissolved.values():
            total += g
        return total

    def heat_capacity(self) -> float:
        """J/K of everything in it."""
        total = 0.0
        for n, ml in self.liquids.items():
            density, c = _props(n)
            total += density * ml * c
        for group in (self.solids, self.dissolved):
            for n, g in group.items():
                total += g * _props(n)[1]
        return total

    def is_empty(self) -> bool:
        return self.mass_g() <= 1e-12


@dataclass
class VesselContents(Portion):
    """A vessel's contents; ``temperature_c`` is the medium's."""

    def liquid_ml(self) -> float:
        return sum(self.liquids.values())

    def solid_g(self) -> float:
        return sum(self.solids.values())

    def dissolved_g(self) -> float:
        return sum(self.dissolved.values())

    def free_water_g(self) -> float:
        return self.liquids.get("water", 0.0) * substance("water").density_g_per_ml

    def take_liquid(self, volume_ml: float) -> Portion:
        """Remove ``volume_ml`` of liquid (with its share of dissolved solute)."""
        total = self.liquid_ml()
        if total <= 0 or volume_ml <= 0:
            return Portion(temperature_c=self.temperature_c)
        f = min(volume_ml / total, 1.0)
        out = Portion(temperature_c=self.temperature_c)
        for name in list(self.liquids):
            out.liquids[name] = self.liquids[name] * f
            self.liquids[name] -= out.liquids[name]
        for name in list(self.dissolved):
            out.dissolved[name] = self.dissolved[name] * f
            self.dissolved[name] -= out.dissolved[name]
        return out

    def take_solid(self, mass_g: float) -> Portion:
        """Remove ``mass_g`` of undissolved solid (in proportion between solids)."""
        total = self.solid_g()
        out = Portion(temperature_c=self.temperature_c)
        if total <= 0 or mass_g <= 0:
            return out
        f = min(mass_g / total, 1.0)
        for name in list(self.solids):
            out.solids[name] = self.solids[name] * f
            self.solids[name] -= out.solids[name]
        return out

    def add(self, portion: Portion) -> None:
        c_self, c_in = self.heat_capacity(), portion.heat_capacity()
        if c_self + c_in > 0:
            self.temperature_c = (c_self * self.temperature_c + c_in * portion.temperature_c) / (c_self + c_in)
        for src, dst in (
            (portion.liquids, self.liquids),
            (portion.solids, self.solids),
            (portion.dissolved, self.dissolved),
        ):
            for name, amount in src.items():
                dst[name] = dst.get(name, 0.0) + amount

    def dissolve(self, dt: float, stir_rpm: float, rate_scale: float = 1.0, crystallisation_scale: float = 1.0) -> None:
        """Advance dissolution / crystallisation of every solute by ``dt`` seconds."""
        water = self.free_water_g()
        names = set(self.solids) | set(self.dissolved)
        for name in names:
            s = substance(name)
            if not s.is_solute:
                continue
            solid = self.solids.get(name, 0.0)
            dissolved = self.dissolved.get(name, 0.0)
            if water <= 0:
                continue
            temperature = min(max(self.temperature_c, s.solubility_table[0][0]), s.solubility_table[-1][0])
            m_sat = saturation_mass_g(name, water, temperature)
            if dissolved < m_sat and solid > 0:
                rate = (
                    DISSOLUTION_K
                    * RELATIVE_RATE.get(name, 1.0)
                    * rate_scale
                    * (1.0 + max(stir_rpm, 0.0) / STIR_REFERENCE_RPM)
                )
                dm = rate * solid ** (2.0 / 3.0) * (1.0 - dissolved / m_sat) * dt
                dm = min(dm, solid, m_sat - dissolved)
            elif dissolved > m_sat:
                dm = (
                    -CRYSTALLISATION_K * crystallisation_scale * (dissolved - m_sat) * (1.0 + solid ** (2.0 / 3.0)) * dt
                )
                dm = max(dm, m_sat - dissolved)
            else:
                continue
            self.solids[name] = solid - dm
            self.dissolved[name] = dissolved + dm

    def dissolved_fraction(self) -> float:
        """Dissolved / (dissolved + undissolved) over all solutes (1.0 with nothing solid)."""
        total = self.solid_g() + self.dissolved_g()
        return 1.0 if total <= 0 else self.dissolved_g() / total

    def as_dict(self) -> dict:
        def plain(d):
            return {k: float(v) for k, v in d.items()}

        return {
            "liquids_ml": plain(self.liquids),
            "solids_g": plain(self.solids),
            "dissolved_g": plain(self.dissolved),
            "liquid_ml": float(self.liquid_ml()),
            "solid_g": float(self.solid_g()),
            "dissolved_total_g": float(self.dissolved_g()),
            "mass_g": float(self.mass_g()),
            "temperature_c": float(self.temperature_c),
            "dissolved_fraction": float(self.dissolved_fraction()),
        }
