"""The real bench composed from its drivers (:mod:`chembt.backends.real`), and compatibility re-exports.

The interfaces live in :mod:`chembt.capabilities`, the drivers in :mod:`chembt.devices`, the
simulated backend with the simulator (:mod:`chembt.sim.backend`); ``chembt.backends.base``
and ``chembt.backends.sim`` re-export them for code written against the old places.
"""
