"""Task and motion planning: the paper's algorithm 1 over optimistic stream planning.

Public API::

    from chembt.tamp import plan_experiment, PlannerOptions
    plan = plan_experiment(experiment, lab, "panda8", seed=0, time_budget=120.0)
    # -> chembt.plan.Plan; raises InputError (a step or lab it cannot plan) or
    #    NoPlanError (names the goal that failed and the streams' last reasons)

Layers, each usable on its own:

* :mod:`chembt.tamp.pddl`: a small PDDL model (read domains, write problems, replay plans);
* :mod:`chembt.tamp.fd`: Fast Downward from the up-fast-downward wheel, a subprocess per
  call in its own temporary directory;
* :mod:`chembt.tamp.streams`: stream declarations (PDDLStream style) bound to samplers;
* :mod:`chembt.tamp.focused`: the adaptive/focused algorithm (optimistic instances with
  placeholder objects, stream plans, failures fed back, complexity raised) and the
  incremental baseline; robot-independent;
* :mod:`chembt.tamp.samplers`: the chemlab domain's samplers, one per job over a shared
  scene model (grasps, placements, IK, pour and view poses, OMPL motions, fcl collision
  tests), each wired to its stream by ``provides()``;
* :mod:`chembt.tamp.goals`: XDL steps -> intermediate goals and loops;
* :mod:`chembt.tamp.planner`: algorithm 1 (goal after goal, scene updated in between).

Options (:class:`PlannerOptions`, each switched off in turn by tools/bench_planning.py):
``reuse_streams`` (keep stream results across goals), ``cheap_streams_first`` (IK before
motions), ``one_step`` (no Fast Downward call for goals one action reaches), ``prune_confs``
(hide configurations of vessels a goal does not touch), ``clear_blockers`` (a vessel in
the way of every grasp is moved first, as a goal of its own), ``algorithm`` ("focused" or
the "incremental" baseline).

The domain and stream declarations are ``domains/chemlab/domain.pddl`` and
``domains/chemlab/streams.pddl``. Plan actions (``Action.name`` is the skill and the PDDL
action): ``move`` (trajectory; args from, to, constrained, holding), ``pick`` / ``place``
(trajectory: approach / descent; args vessel, pose, grasp, q_pre, q_grasp, q_lift,
T_world_tcp, lift_trajectory / retreat_trajectory), ``tare`` (device, vessel), ``pour``
(vessel, target, reagent, scale, q, pour_direction, target_g [, target_ml]), ``stir``
(vessel, device, speed_rpm, duration_s), ``heat`` (vessel, device, temperature_c, active
| off), ``observe_turbidity`` (vessel, q, threshold), ``wait`` (duration_s).
"""

import importlib

# The planner loads on first use: it brings the samplers, and with them OMPL, pinocchio and
# fcl (two seconds); code that only needs the PDDL model or the goals should not pay for them.
_LAZY = {"plan_experiment": "planner", "PlannerOptions": "planner"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"chembt.tamp.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'chembt.tamp' has no attribute {name!r}")


__all__ = ["plan_experiment", "PlannerOptions"]
