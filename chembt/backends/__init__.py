"""Backends: the simulated lab and the real one behind one interface (chembt.backends.base)."""
