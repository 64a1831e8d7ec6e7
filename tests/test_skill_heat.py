"""heat: regulate on the probe (or the plate), hold, respect limits, and notice a probe left out."""

import pytest

from chembt.bt.skill import SkillContext
from chembt.errors import InputError
from chembt.testing.fakes import FakeBackend


def test_heat_on_the_simulated_plate(skill_runner, sim_backend):
    run = skill_runner("heat", {"temperature": "45 °C", "sensor": "plate", "hold": "10 s"})
    assert run.status == "SUCCESS", run.message
    plate = [e["value"] for e in run.of_kind("reading") if e.get("quantity") == "plate_temperature"]
    assert plate[-1] == pytest.approx(45, abs=2.0) and plate[0] < 30
    assert sim_backend.truth.temperatures()  # the heater is still on: later steps happen hot


def test_a_probe_not_in_the_medium_is_reported(skill_runner):
    # the dish on the simulated hotplate is empty: the probe reads the air
    run = skill_runner("heat", {"temperature": "40 °C", "probe_check": "30 s"})
    assert run.status == "FAILURE" and "is the probe in the medium?" in run.message
    assert run.sim_time_s < 200


def test_heat_on_the_probe_holds_then_succeeds(skill_context, skill_runner):
    skill_context.backend = FakeBackend()
    run = skill_runner("heat", {"temperature": "35 °C", "tolerance": "0.5 °C", "hold": "20 s"}, context=skill_context)
    assert run.status == "SUCCESS"
    probe = [e for e in run.of_kind("reading") if e["quantity"] == "probe_temperature"]
    within = [e["t"] for e in probe if abs(e["value"] - 35) <= 0.5]
    assert probe[-1]["t"] - within[0] >= 20.0 - 1e-6


def test_heat_times_out_and_switches_the_heater_off(skill_context, skill_runner):
    backend = FakeBackend()
    backend.devices["hotplate"].tau_s = 1e6  # a heater that barely warms
    skill_context.backend = backend
    run = skill_runner("heat", {"temperature": "80 °C", "timeout": "30 s"}, context=skill_context)
    assert run.outcome.outcome == "aborted" and "timed out after 30" in run.outcome.reason
    assert not backend.devices["hotplate"].heating


def test_setpoints_beyond_the_lab_limits_are_refused_before_running(chembt_lab):
    from skills.heat import Heat

    with pytest.raises(InputError, match="above the vessel dish limit of 120"):
        Heat("heat", {"temperature": "130 °C", "vessel": "dish"}, SkillContext(lab=chembt_lab))
    with pytest.raises(InputError, match="'temperature'.*above the maximum 340"):
        Heat("heat", {"temperature": "400 °C"}, SkillContext(lab=chembt_lab))
