"""stir: the stirrer runs at the speed for the duration, is checked by its read-back, and stops."""

import pytest

from chembt.testing.fakes import FakeBackend


def test_stir_on_the_simulated_hotplate(skill_runner, sim_backend):
    run = skill_runner("stir", {"speed_rpm": "350 rpm", "duration_s": "20 s"})
    assert run.status == "SUCCESS", run.message
    assert run.sim_time_s == pytest.approx(20.0, abs=0.05)
    commands = [e["command"] for e in run.of_kind("command") if e["device"] == "hotplate"]
    assert commands[:2] == ["set_stir_speed", "start_stirrer"] and "stop_stirrer" in commands
    speeds = [e["value"] for e in run.of_kind("reading") if e.get("quantity") == "stir_speed"]
    assert len(speeds) >= 15 and max(speeds) == pytest.approx(350, abs=30)
    for _ in range(500):  # the motor runs down after the stop
        sim_backend.step(0.01)
    assert sim_backend.truth.stir_rpm("hotplate") == pytest.approx(0.0, abs=1.0)


def test_stir_left_on(skill_runner, sim_backend):
    run = skill_runner("stir", {"speed_rpm": "200 rpm", "continuous": True})
    assert run.status == "SUCCESS" and run.sim_time_s < 6.0
    assert sim_backend.truth.stir_rpm("hotplate") > 100


def test_a_stirrer_that_does_not_turn_fails_with_the_read_back(skill_context, skill_runner, monkeypatch):
    backend = FakeBackend()
    monkeypatch.setattr(
        backend.devices["hotplate"],
        "read_stir_speed",
        lambda: __import__("chembt.backends.base", fromlist=["Reading"]).Reading(0.0, "rpm"),
    )
    skill_context.backend = backend
    run = skill_runner("stir", {"speed_rpm": "400 rpm", "duration_s": "1 min"}, context=skill_context)
    assert run.status == "FAILURE" and "stirrer not turning" in run.message and "400 rpm" in run.message
    assert run.sim_time_s < 7.0 and not backend.devices["hotplate"].stirring
    assert run.outcome.outcome == "aborted"
