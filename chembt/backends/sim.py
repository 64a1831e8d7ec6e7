"""Compatibility: the simulated backend lives with the simulator, in :mod:`chembt.sim.backend`."""

from chembt.sim.backend import *  # noqa: F401,F403
from chembt.sim.backend import SimBackend, SimClock  # noqa: F401 (the names most code imported)
