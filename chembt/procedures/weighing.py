"""Weighing a solid by difference: the names of the two readings, and the mass they give.

A chemist does not trust the scale under the dish for a few grams of solid: the stock's
beaker is weighed on the precision balance before the pour and again after it, and what
it lost is what went into the dish (0.01 g, where the hotplate's scale resolves 1 g). The
planner names the two ``weigh`` readings with :func:`solid_weight_key`; the weigh skill
keeps them under ``/procedure/weights``; :func:`solid_by_difference` turns them into the
mass the solubility is computed with.
"""

from __future__ import annotations

from dataclasses import dataclass

PREFIX = "solid:"
WHEN = ("before", "after")


def solid_weight_key(reagent: str, when: str) -> str:
    """The blackboard name of the stock's weight ``when`` ("before"/"after") its pour."""
    if when not in WHEN:
        raise ValueError(f"when: one of {WHEN}, got {when!r}")
    return f"{PREFIX}{reagent}:{when}"


@dataclass(frozen=True)
class WeighedSolid:
    reagent: str  # the name it was poured under (the XDL's)
    before_g: float
    after_g: float

    @property
    def mass_g(self) -> float:
        return round(self.before_g - self.after_g, 6)


def solid_by_difference(weights: dict) -> dict[str, WeighedSolid]:
    """Every solid weighed before and after its pour, by reagent name (incomplete pairs left out)."""
    found: dict[str, dict[str, float]] = {}
    for key, value in (weights or {}).items():
        if not isinstance(key, str) or not key.startswith(PREFIX):
            continue
        reagent, _, when = key[len(PREFIX):].rpartition(":")
        if reagent and when in WHEN and isinstance(value, (int, float)):
            found.setdefault(reagent, {})[when] = float(value)
    return {r: WeighedSolid(r, w["before"], w["after"]) for r, w in found.items() if len(w) == 2}
