"""RefineBeforeGrasp with the real perception on the simulated lab: look, find the moved vessel, replan, grasp."""

import numpy as np
import pytest
from test_skill_pick import grasp_motions

from chembt.plan import Action, Goal, Plan


@pytest.mark.slow
@pytest.mark.chembt_seed(0)
def test_refine_before_grasp_finds_the_moved_vessel_and_grasps_it(
    skill_context, skill_runner, sim_backend, chembt_lab, tmp_path
):
    """The plan believes the layout's nominal pose; the simulator put the beaker elsewhere (by seed)."""
    from chembt.bt.clock import SimClock
    from chembt.bt.compiler import compile_plan
    from chembt.bt.executive import Executive
    from chembt.bt.record import RunRecord, read_events
    from chembt.cli.run import make_perception, make_planner

    nominal = np.array(chembt_lab.vessels["nacl_beaker"].pose, dtype=float)
    true = sim_backend.truth.vessel_pose("nacl_beaker")
    offset = np.linalg.norm(true[:3, 3] - nominal[:3, 3])
    assert 0.005 < offset < 0.05  # further than perception's noise, within RefineBeforeGrasp's bound
    skill_context.planner = make_planner(skill_context.robot, chembt_lab, seed=0)
    skill_context.perception = make_perception(sim_backend, chembt_lab, skill_context.robot, skill_context.planner)
    # the neighbours as the camera sees them (chembt run's look-around, the first subtree of a run); the plan still
    # believes the layout
    look = skill_runner("look_around", {})
    assert look.status == "SUCCESS", look.message
    m = grasp_motions(sim_backend, skill_context.robot, chembt_lab, "nacl_beaker", nominal)
    plan = Plan(
        "refine",
        "paper_lab",
        "panda8",
        0,
        [
            Goal(
                0,
                "pick the salt",
                [
                    Action("move", {}, m["to_pre"]),
                    Action(
                        "pick",
                        {"vessel": "nacl_beaker", "pose": nominal.tolist(), "lift_trajectory": m["lift"].to_json()},
                        m["approach"],
                    ),
                ],
            )
        ],
    )
    root = compile_plan(plan, skill_context)
    outcome = Executive(root, skill_context, SimClock(sim_backend), RunRecord(tmp_path)).run()
    assert outcome.outcome == "done", outcome.reason
    events = read_events(tmp_path)
    (refine,) = [e for e in events if e["kind"] == "refine"]
    assert refine["outcome"] == "replanned" and refine["shift_m"] == pytest.approx(offset, abs=0.005)
    assert sim_backend.truth.held_vessel() == "nacl_beaker"
