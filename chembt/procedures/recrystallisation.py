"""The recrystallisation report: dissolved hot, clouding again as it cools.

Alum is dissolved in hot water on the hotplate (the turbidity falls to a clear level), then
the solution cools and crystals form (the turbidity rises again). The report says whether
each happened, at what temperature, and how much the turbidity rose: a rise of
``rise_fraction`` above the clear level counts as crystals observed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from chembt.errors import InputError

PHASES = ("heating", "hot", "cooling")


@dataclass
class RecrystallisationMonitor:
    clear_threshold: float = 0.02  # successive hot observations this close: dissolved
    rise_fraction: float = 0.15  # turbidity this far above the clear level: crystals
    observations: list[dict] = field(default_factory=list)

    def observe(self, phase: str, turbidity: float, temperature_c: float | None, t: float) -> None:
        if phase not in PHASES:
            raise InputError(f"recrystallisation: phase must be one of {', '.join(PHASES)}, got {phase!r}")
        if not math.isfinite(turbidity):
            raise InputError(f"recrystallisation: turbidity must be a number, got {turbidity!r}")
        self.observations.append(
            {"phase": phase, "turbidity": float(turbidity), "temperature_c": temperature_c, "t": float(t)}
        )

    def _hot(self) -> list[dict]:
        return [o for o in self.observations if o["phase"] in ("heating", "hot")]

    def clear_level(self) -> float | None:
        """The turbidity of the hot solution once successive observations stopped changing.

        Two successive looks this close, well below the most turbid look *before* them (the
        reference look before heating, or an earlier hot one): a dish that clouds later (water
        evaporating while it stands hot) does not make an earlier steady pair "dissolved".
        """
        hot = self._hot()
        for i, (a, b) in enumerate(zip(hot, hot[1:]), start=1):
            if abs(b["turbidity"] - a["turbidity"]) / max(abs(a["turbidity"]), 1e-9) < self.clear_threshold:
                if b["turbidity"] < 0.7 * max(o["turbidity"] for o in hot[: i + 1]):
                    return b["turbidity"]
        return None

    def dissolved(self) -> bool:
        return self.clear_level() is not None

    def crystals(self) -> dict | None:
        """The first cooling observation clouded above the clear level, or None."""
        clear = self.clear_level()
        if clear is None:
            return None
        for o in self.observations:
            if o["phase"] == "cooling" and o["turbidity"] > clear * (1.0 + self.rise_fraction):
                return o
        return None

    def satisfies(self, until: str | None) -> bool:
        """Whether the monitor's condition holds: ``"dissolved"`` (dissolved hot), ``"crystals"``, or None (always)."""
        if until is None:
            return True
        if until == "dissolved":
            return self.dissolved()
        if until == "crystals":
            return self.crystals() is not None
        raise InputError(f"recrystallisation: until must be 'dissolved' or 'crystals', got {until!r}")

    def report(self) -> dict:
        clear = self.clear_level()
        crystals = self.crystals()
        cooling = [o for o in self.observations if o["phase"] == "cooling"]
        hot = self._hot()
        return {
            "dissolved_hot": clear is not None,
            "dissolved_at_c": next(
                (o["temperature_c"] for o in hot if clear is not None and o["turbidity"] <= clear * 1.02), None
            ),
            "clear_turbidity": clear,
            "crystals_observed": crystals is not None,
            "crystals_at_c": crystals["temperature_c"] if crystals else None,
            "final_turbidity": cooling[-1]["turbidity"] if cooling else None,
            "turbidity_rise_pct": (100.0 * (cooling[-1]["turbidity"] - clear) / clear) if (cooling and clear) else None,
            "observations": len(self.observations),
        }
