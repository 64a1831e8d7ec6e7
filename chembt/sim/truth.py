"""Ground truth of a simulated run, for tests and evaluation tools only.

Skills and the executive must never use this (tests/test_truth_isolation.py fails if any
module under skills/ or chembt/bt imports chembt.sim): a controller that read it would
work in simulation only. Everything here is what the simulator knows and a robot does not:
the vessels' real poses and contents, what was spilled, the true loads on the scales, the
real temperatures, the grasp's geometry, contacts, and the randomised parameters.
"""

from __future__ import annotations

import numpy as np

from chembt.chemistry import solubility_g_per_100g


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
        """Everything in vessels, in flight and spilled: constant unless something is wrong."""
        physics = self._b._physics
        return float(
            sum(vp.contents.mass_g() for vp in physics.vessels.values()) + self.in_flight_g() + self.spilled_total_g()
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

    # -- the run's truth, for its record -------------------------------------------------------
    def simulation_block(self, results: dict) -> dict:
        """summary.json's ``simulation`` block, written after the run for evaluation only.

        The seed, the parameters drawn, and the truth of what the run measured: the solubility
        of its solute at the dish's true temperature when the probe read what the run reports
        (the reported temperature less the probe's drawn offset).
        """
        block: dict = {"seed": self._b.seed, "parameters": self._b.parameters}
        solubility = results.get("solubility") if isinstance(results.get("solubility"), dict) else {}
        reported = results.get("temperature_c", solubility.get("temperature_c"))
        solute = solubility.get("solute")
        if solute and reported is not None:
            offset = float((self._b.parameters.get("thermal") or {}).get("probe_offset_c", 0.0))
            true_c = float(reported) - offset
            block["truth"] = {
                "solubility_g_per_100g": round(solubility_g_per_100g(solute, true_c), 4),
                "temperature_c": round(true_c, 2),
            }
        return block
