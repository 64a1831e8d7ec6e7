"""Fast Downward's planning effort is charged by the problem's size, not as a flat sum per call (issue 20.6).

On the long bench the old task planner's clearing loop grew its problems to 10 000-35 000 facts, each
taking seconds to translate, and each call was charged 0.15 s of effort: the wall time far exceeded the
budget. The charge must grow with the problem, and depend on the problem only (never on the clock)."""

from __future__ import annotations

import re

from test_determinism import GRIPPER_DOMAIN, gripper_problem

from chembt import effort
from chembt.tamp import fd


def charged(problem: str) -> tuple[int, int]:
    """Nanoseconds of effort one call charged, and the states its search evaluated."""
    before = effort.spent_ns()
    result = fd.solve(GRIPPER_DOMAIN, problem)
    assert result.plan is not None
    states = re.findall(r"Evaluated (\d+) state", result.log)
    return effort.spent_ns() - before, int(states[-1])


def test_a_larger_problem_costs_more_than_its_search_alone():
    small, small_states = charged(gripper_problem(3))
    large, large_states = charged(gripper_problem(40))
    state_ns = round(effort.COST_S["fd_state"] * 1e9)
    # beyond the states its search evaluated, the 40-ball problem's translation is charged more (old: 0.15 s each)
    assert (large - large_states * state_ns) - (small - small_states * state_ns) > 0.02e9
    # and the charge depends on the problem alone: the same call twice, the same nanoseconds
    assert charged(gripper_problem(40)) == (large, large_states)


def test_the_charge_counts_the_atoms_given_and_the_task_translated():
    before = effort.spent_ns()
    fd.charge_size("(define (problem p) (:init (a x) (b y)))")
    fd.charge_translated("Translator task size: 1000\n")
    expected = effort.COST_S["fd_call"] + 5 * effort.COST_S["fd_atom"] + 1000 * effort.COST_S["fd_task"]
    assert abs((effort.spent_ns() - before) / 1e9 - expected) < 1e-8
