"""tare: zero the balance or the hotplate's scale, and wait for a stable zero."""

import py_trees

from chembt.backends.base import Reading
from chembt.testing.fakes import FakeBackend


def test_tare_the_balance_under_the_water_beaker(skill_runner, sim_backend):
    assert sim_backend.truth.true_load_g("balance") > 100  # the water beaker stands on it
    run = skill_runner("tare", {})
    assert run.status == "SUCCESS", run.message
    last = [e for e in run.of_kind("reading") if e["device"] == "balance"][-1]
    assert abs(last["value"]) <= 0.02 and last["stable"]


def test_tare_the_hotplate_scale(skill_runner):
    run = skill_runner("tare", {"device": "hotplate"})
    assert run.status == "SUCCESS", run.message
    assert "hotplate reads 0" in run.message
    # when it was zeroed, for a measurement that reads the scale across steps (the solubility search's dish)
    zeroed = py_trees.blackboard.Blackboard.storage["/scales/zeroed"]
    assert set(zeroed) == {"hotplate"} and zeroed["hotplate"] >= 0.0


def test_a_scale_that_never_settles_fails_with_its_last_reading(skill_context, skill_runner, monkeypatch):
    backend = FakeBackend()
    monkeypatch.setattr(backend.devices["balance"], "read", lambda: Reading(3.17, "g", False, backend.clock.now()))
    skill_context.backend = backend
    run = skill_runner("tare", {"settle": "5 s"}, context=skill_context)
    assert run.status == "FAILURE"
    assert "did not settle at zero within 5 s" in run.message and "3.17 g, unstable" in run.message
