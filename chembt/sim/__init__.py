"""The simulated lab: the default backend every run meets first, and the bench skills are tested on.

Public API::

    from chembt.sim import SimBackend
    backend = SimBackend(lab, robot=None, seed=0, gui=False, devices_over_serial=False)
        # lab: a chembt.world.layout.Lab or a layout path; robot: "panda7" | "panda8" | a Robot,
        # None = the layout's robot
    backend.arm / .gripper / .camera / .devices / .clock    # chembt.capabilities interfaces
    backend.step(dt)          # advance the simulated time (substeps of at most 10 ms)
    backend.safe_stop()       # heaters and stirrers off, the arm halted; returns the stops that failed
    backend.close()           # release pybullet and any serial emulators
    backend.parameters        # the per-seed randomised physics, a JSON-able dict for the run record
    backend.timing            # {"sim_time_s", "wall_time_s", "steps"}
    backend.truth             # chembt.sim.truth.SimTruth: ground truth, for tests and evaluation only

Modules: backend (SimBackend: the arm, gripper, camera and twins stepped together), world (pybullet scene), physics (pouring, spilling, dissolving, heating, loads),
flow (weir and Beverloo flow with avalanches), geometry (tilted free surfaces), contents
(dissolution and crystallisation), thermal (hotplate), scales (delayed IKA scale, settling
balance), devices (the simulated hotplate and balance twins), grasping, camera (rendering
and appearance), parameters (per-seed randomisation), truth, meshes, and scripted (plain
joint-space moves and side grasps for the simulator's tests and tools/bench_sim.py).

Skills and chembt.bt must never import this package: they get a Backend.
"""

from __future__ import annotations

from chembt.sim.backend import SimBackend

__all__ = ["SimBackend"]
