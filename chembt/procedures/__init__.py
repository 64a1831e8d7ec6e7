"""Chemistry procedures that run across skills: solubility and recrystallisation.

Public API::

    from chembt.procedures import SolubilityProcedure, IncrementPolicy, RecrystallisationMonitor
    proc = SolubilityProcedure("nacl", solute_g=5.0)
    proc.next_increment_g                       # water (g) to add next
    proc.observe(water_g, turbidity, temp_c)    # after stirring; True once dissolved
    proc.result()  # {"solubility_g_per_100g", "water_g", "water_interval_g", "temperature_c", ...}

Blind: no procedure reads a handbook solubility; ``estimate_g_per_100g`` is the chemist's, from the experiment.

The procedures are pure (fed measurements, no devices) and unit-tested without a robot;
the skills observe_turbidity and weigh feed them on the blackboard under
``/procedure/solubility``. Weighing by difference (the solute's stock and the water
beaker on the balance, cross-checked against the pours' readings) is
:mod:`chembt.procedures.weighing`.
"""

from chembt.procedures.recrystallisation import RecrystallisationMonitor
from chembt.procedures.solubility import (
    IncrementPolicy,
    Observation,
    SecondDish,
    SolubilityProcedure,
    StirOn,
    error_pct,
    relative_change,
    second_dish,
    solubility_g_per_100g,
    start_solubility,
)
from chembt.procedures.weighing import (
    BeakerLedger,
    BeakerReading,
    DishLoss,
    SoluteMass,
    WaterWeighing,
    poured_into,
    solute_mass,
    water_by_difference,
)

__all__ = [
    "BeakerLedger",
    "BeakerReading",
    "DishLoss",
    "IncrementPolicy",
    "Observation",
    "RecrystallisationMonitor",
    "SecondDish",
    "SolubilityProcedure",
    "SoluteMass",
    "StirOn",
    "WaterWeighing",
    "error_pct",
    "poured_into",
    "relative_change",
    "second_dish",
    "solubility_g_per_100g",
    "solute_mass",
    "start_solubility",
    "water_by_difference",
]
