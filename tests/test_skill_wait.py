"""wait: time passes on the run clock, not the wall clock."""

import time

import pytest

from chembt.errors import InputError


def test_wait_costs_simulated_time_only(skill_runner):
    start = time.monotonic()
    run = skill_runner("wait", {"duration_s": "1.5 min"})
    assert run.status == "SUCCESS" and run.message == "waited 90 s"
    assert run.sim_time_s == pytest.approx(90.0, abs=0.02)
    assert time.monotonic() - start < 45.0  # at least 2x faster than real time even on a loaded 2-core machine
    progress = run.of_kind("progress")
    assert progress[-1]["done"] == pytest.approx(90.0, abs=0.02) and progress[-1]["total"] == 90.0


def test_wait_refuses_a_negative_duration(skill_runner):
    with pytest.raises(InputError, match="skill wait.*'duration_s'.*below the minimum"):
        skill_runner("wait", {"duration_s": "-3 s"})
