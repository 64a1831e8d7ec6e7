"""Ground truth of a simulated run, for tests and evaluation tools only.

Skills and the executive must never use this (tests/test_truth_isolation.py fails if any
module under skills/ or chembt/bt imports chembt.sim): a controller that read it would
work in simulation only. Everything here is what the simulator knows and a robot does not:
the vessels' real poses and contents, what was spilled, the true loads on the scales, the
real temperatures, the grasp's geometry, contacts, and the randomised parameters.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

from chembt.chemistry import solubility_g_per_100g, substance

# The sample's curve against the handbook's: f(T) = f20 (1 + k (T - 20 °C) / 100 K), drawn per seed and solute.
# A batch 2-8 % impure or partly dehydrated, a hydrate counted with the wrong water, a probe a degree or two off
# (2-6 % on a steep curve such as KNO3's or alum's) each move the measured curve by a few percent; together they
# stay within +-15 %: f20 within +-12 %, k within +-3 %, so that |f - 1| <= 15 % from 0 to 100 °C.
FACTOR_20C_SPREAD = 0.12
FACTOR_SLOPE_SPREAD = 0.03
FACTOR_LIMIT = 0.15
# A solute with no handbook curve (``mystery``): log-uniform 2-300 g per 100 g of water at 20 °C (from
# benzoic acid's 0.3 to sucrose's 200, and beyond), van 't Hoff temperature dependence
# S(T) = S20 exp(-dH/R (1/T - 1/293.15 K)) with dH drawn from -5 kJ/mol (a weakly retrograde salt such as
# Li2SO4's) to +35 kJ/mol (as steep as KNO3's or alum's curve between 20 and 60 °C); NaCl's is about 2,
# sucrose's 7 and KCl's 10 kJ/mol on this form.
UNKNOWN_S20_RANGE = (2.0, 300.0)
UNKNOWN_ENTHALPY_KJ_PER_MOL = (-5.0, 35.0)
UNKNOWN_RELATIVE_RATE = (0.3, 1.0)  # how fast its crystals dissolve relative to salt's
GAS_CONSTANT = 8.314462618
T20_K = 293.15
CURVE_RANGE_C = (0.0, 100.0)  # a drawn curve is held constant outside (the liquid water range)
SAME_TEMPERATURE_K = 0.002  # closer than this, the last answer stands (0.01 % on the steepest curve)


def draw_curve(seed: int, name: str) -> dict:
    """The seed's true solubility curve of ``name``: a deviation from its handbook curve, or a curve of its own.

    Each solute draws from a stream of its own (the seed and the name's CRC), so adding a substance to the
    registry leaves every other solute's truth (and every other parameter) of a seed as it was.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 17, zlib.crc32(name.encode())]))
    s = substance(name)
    if _has_curve(s):
        return {
            "kind": "handbook_deviation",
            "factor_20c": float(rng.uniform(1.0 - FACTOR_20C_SPREAD, 1.0 + FACTOR_20C_SPREAD)),
            "factor_slope_per_100k": float(rng.uniform(-FACTOR_SLOPE_SPREAD, FACTOR_SLOPE_SPREAD)),
        }
    lo, hi = UNKNOWN_S20_RANGE
    return {
        "kind": "drawn",
        "s20_g_per_100g": float(math.exp(rng.uniform(math.log(lo), math.log(hi)))),
        "enthalpy_kj_per_mol": float(rng.uniform(*UNKNOWN_ENTHALPY_KJ_PER_MOL)),
        "relative_rate": float(rng.uniform(*UNKNOWN_RELATIVE_RATE)),
    }


def _has_curve(s) -> bool:
    return bool(s.solubility_table)


class SampleCurves:
    """The simulated sample's true solubility (g as handled per 100 g of free water) against temperature.

    Built from the curves drawn per seed (``parameters["truth"]``); a solute not drawn there (a substance a
    layout added) draws its curve on first use from the same seed, so every solute has one.
    """

    def __init__(self, seed: int, curves: dict):
        self.seed = int(seed)
        self.curves = curves
        self._resolved: dict[str, tuple] = {}  # name as asked -> (substance, its curve): dissolution asks every step
        self._last: dict[str, tuple] = {}  # name -> (temperature, solubility, curve) last answered

    def _resolve(self, name: str) -> tuple:
        found = self._resolved.get(name)
        if found is None or self.curves.get(found[0].name) is not found[1]:
            s = substance(name)
            if s.name not in self.curves:
                self.curves[s.name] = draw_curve(self.seed, s.name)
            found = self._resolved[name] = (s, self.curves[s.name])
        return found

    def curve(self, name: str) -> dict:
        return self._resolve(name)[1]

    def factor(self, name: str, temperature_c: float) -> float:
        """The sample's solubility over the handbook's (1.0 +- 0.15); only for a solute with a handbook curve."""
        c = self.curve(name)
        t = min(max(float(temperature_c), CURVE_RANGE_C[0]), CURVE_RANGE_C[1])
        f = c["factor_20c"] * (1.0 + c["factor_slope_per_100k"] * (t - 20.0) / 100.0)
        return min(max(f, 1.0 - FACTOR_LIMIT), 1.0 + FACTOR_LIMIT)

    def g_per_100g(self, name: str, temperature_c: float) -> float:
        s, c = self._resolve(name)
        last = self._last.get(name)
        if last is not None and last[2] is c and abs(last[0] - temperature_c) < SAME_TEMPERATURE_K:
            return last[1]
        value = self._g_per_100g(s, c, temperature_c)
        self._last[name] = (float(temperature_c), value, c)
        return value

    def _g_per_100g(self, s, c: dict, temperature_c: float) -> float:
        if c["kind"] == "handbook_deviation":
            table = s.solubility_table
            t = min(max(float(temperature_c), table[0][0]), table[-1][0])
            return solubility_g_per_100g(s.name, t) * self.factor(s.name, t)
        t = min(max(float(temperature_c), CURVE_RANGE_C[0]), CURVE_RANGE_C[1]) + 273.15
        dh = c["enthalpy_kj_per_mol"] * 1000.0
        return c["s20_g_per_100g"] * math.exp(-dh / GAS_CONSTANT * (1.0 / t - 1.0 / T20_K))

    def relative_rate(self, name: str) -> float | None:
        """A drawn solute's dissolution rate relative to salt's (None: the solute's own, in contents.py)."""
        return self.curve(name).get("relative_rate")


class SimTruth:
    def __init__(self, backend):
        self._b = backend

    # -- where things are --------------------------------------------------------------
    def vessel_pose(self, vessel_id: str) -> np.ndarray:
        return self._b._world.vessel_poses[vessel_id].copy()

    def vessel_poses(self) -> dict[str, np.ndarray]:
        return {vid: T.copy() for vid, T in self._b._world.vessel_poses.items()}

    def support(self, vessel_id: str) -> str | None:
        """ "table", a device id, None while held, "floor" after a fall."""
        return self._b._physics.vessels[vessel_id].support

    def held_vessel(self) -> str | None:
        return self._b.gripper._held

    def T_tcp_vessel(self) -> np.ndarray | None:
        """Where the held vessel (its bottom centre) sits in the TCP frame, as the fingers hold it."""
        T = self._b.gripper._T_tcp_vessel
        return None if T is None or self._b.gripper._held is None else T.copy()

    def last_grasp(self) -> str:
        """Why the last close held what it held (or nothing)."""
        return self._b.gripper._reason

    def tcp_pose(self) -> np.ndarray:
        return self._b._T_world_tcp()

    def collisions(self, margin: float = 0.0) -> list[dict]:
        """Robot links touching anything now (the held vessel excluded)."""
        held = self._b.gripper._held
        return self._b._world.robot_contacts(ignore={held} if held else set(), margin=margin)

    def collision_events(self) -> list[dict]:
        """Contacts seen while the arm moved (checked every few control steps)."""
        return list(self._b._collision_events)

    # -- what they hold ------------------------------------------------------------------
    def contents(self, vessel_id: str) -> dict:
        return self._b._physics.vessels[vessel_id].contents.as_dict()

    def dissolved_fraction(self, vessel_id: str) -> float:
        return self._b._physics.vessels[vessel_id].contents.dissolved_fraction()

    def spilled(self) -> dict[str, float]:
        """Grams spilled per substance (landed outside every vessel)."""
        return dict(self._b._physics.spilled)

    def spilled_total_g(self) -> float:
        return float(sum(self._b._physics.spilled.values()))

    def spills(self) -> list[dict]:
        return [s.as_dict() for s in self._b._physics.spills]

    def in_flight_g(self) -> float:
        return float(sum(p.portion.mass_g() for p in self._b._physics.parcels))

    def total_mass_g(self) -> float:
        """Everything in vessels, in flight, spilled and evaporated: constant unless something is wrong."""
        physics = self._b._physics
        return float(
            sum(vp.contents.mass_g() + vp.evaporated_g for vp in physics.vessels.values())
            + self.in_flight_g()
            + self.spilled_total_g()
        )

    def avalanches(self, vessel_id: str) -> int:
        return self._b._physics.vessels[vessel_id].granular.avalanches

    # -- devices -----------------------------------------------------------------------
    def true_load_g(self, device_id: str) -> float:
        """The real mass standing on a scale now (vessels and contents), before delay and tare."""
        return float(self._b._physics.load_on(device_id))

    def temperatures(self) -> dict:
        out = {"ambient_c": self._b._physics.ambient_c, "plates": {}, "vessels": {}}
        for did, twin in self._b._twins.items():
            if hasattr(twin, "thermal"):
                out["plates"][did] = twin.thermal.plate_c
        for vid, vp in self._b._physics.vessels.items():
            out["vessels"][vid] = vp.contents.temperature_c
        return out

    def stir_rpm(self, device_id: str) -> float:
        return float(self._b._twins[device_id].stir_rpm)

    @property
    def parameters(self) -> dict:
        return self._b.parameters

    # -- the sample ----------------------------------------------------------------------
    def solubility_g_per_100g(self, solute: str, temperature_c: float) -> float:
        """The seed's true solubility of ``solute`` (g as handled per 100 g of water), not the handbook's."""
        return float(self._b._physics.curves.g_per_100g(solute, temperature_c))

    def evaporated_g(self, vessel_id: str) -> float:
        """Water that has evaporated from ``vessel_id`` since the run began."""
        return float(self._b._physics.vessels[vessel_id].evaporated_g)

    def hidden_solid_g(self, vessel_id: str) -> float:
        """Undissolved solid under the stir bar or at the rim, which the camera does not see."""
        return float(self._b._physics.vessels[vessel_id].contents.hidden_g())

    # -- the run's truth, for its record -------------------------------------------------------
    def simulation_block(self, results: dict) -> dict:
        """summary.json's ``simulation`` block, written after the run for evaluation only.

        The seed, the parameters drawn, and the truth of what the run measured: the seed's true
        solubility of its solute (not the handbook's) at the dish's true temperature when the probe
        read what the run reports (the reported temperature less the probe's drawn offset), with the
        handbook's value there beside it (None for a solute without a handbook curve).
        """
        block: dict = {"seed": self._b.seed, "parameters": self._b.parameters}
        solubility = results.get("solubility") if isinstance(results.get("solubility"), dict) else {}
        reported = results.get("temperature_c", solubility.get("temperature_c"))
        solute = solubility.get("solute")
        if solute and reported is not None:
            offset = float((self._b.parameters.get("thermal") or {}).get("probe_offset_c", 0.0))
            true_c = float(reported) - offset
            s = substance(solute)
            handbook = None
            if _has_curve(s) and s.solubility_table[0][0] <= true_c <= s.solubility_table[-1][0]:
                handbook = round(solubility_g_per_100g(s.name, true_c), 4)
            block["truth"] = {
                "solubility_g_per_100g": round(self.solubility_g_per_100g(s.name, true_c), 4),
                "temperature_c": round(true_c, 2),
                "handbook_g_per_100g": handbook,
            }
        else:
            undissolved = self.undissolved_in_water()
            if undissolved:  # a run that ended with a bound ("the dish is full"): the truth to check it against
                block["truth"] = {"undissolved": undissolved}
        return block

    def undissolved_in_water(self) -> dict:
        """Per vessel holding water and undissolved solid at the end: each solid's true solubility at the
        vessel's true temperature, and how much of it is there (g), for a run that reported no solubility."""
        found: dict = {}
        for vid, vp in sorted(self._b._physics.vessels.items()):
            c = vp.contents
            if c.free_water_g() <= 0.0:
                continue
            solids = {n: c.solids.get(n, 0.0) + c.hidden.get(n, 0.0) for n in {**c.solids, **c.hidden}}
            solids = {n: g for n, g in sorted(solids.items()) if g > 0.0}
            if not solids:
                continue
            found[vid] = {
                "temperature_c": round(float(c.temperature_c), 2),
                "water_g": round(c.free_water_g(), 3),
                "solids": {
                    n: {
                        "undissolved_g": round(g, 4),
                        "dissolved_g": round(float(c.dissolved.get(n, 0.0)), 4),
                        "solubility_g_per_100g": round(self.solubility_g_per_100g(n, float(c.temperature_c)), 4),
                    }
                    for n, g in solids.items()
                },
            }
        return found
