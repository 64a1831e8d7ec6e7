"""Chemistry procedures that run across skills: solubility and recrystallisation.

Public API::

    from chembt.procedures import SolubilityProcedure, IncrementPolicy, RecrystallisationMonitor
    proc = SolubilityProcedure("nacl", solute_g=5.0)
    proc.next_increment_g                       # water (g) to add next
    proc.observe(water_g, turbidity, temp_c)    # after stirring; True once dissolved
    proc.result()  # {"solubility_g_per_100g", "water_g", "water_interval_g", "temperature_c", ...}

The procedures are pure (fed measurements, no devices); the skills observe_turbidity and
weigh feed them on the blackboard under ``/procedure/solubility``.
"""

from chembt.procedures.recrystallisation import RecrystallisationMonitor
from chembt.procedures.solubility import IncrementPolicy, Observation, SolubilityProcedure, error_pct, solubility_g_per_100g

__all__ = ["IncrementPolicy", "Observation", "RecrystallisationMonitor", "SolubilityProcedure", "error_pct",
           "solubility_g_per_100g"]
