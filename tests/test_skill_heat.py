"""heat: regulate on the probe (or the plate), hold, respect limits, and notice a probe left out."""

import pytest

from chembt.backends import base
from chembt.bt.skill import SkillContext
from chembt.errors import InputError
from chembt.testing.fakes import FakeBackend


def test_heat_on_the_simulated_plate(skill_runner, sim_backend):
    run = skill_runner("heat", {"temperature_c": "45 °C", "sensor": "plate"})
    assert run.status == "SUCCESS", run.message
    plate = [e["value"] for e in run.of_kind("reading") if e.get("quantity") == "plate_temperature"]
    assert plate[-1] == pytest.approx(45, abs=2.0) and plate[0] < 30
    commands = [e["command"] for e in run.of_kind("command")]
    assert commands[:2] == ["set_temperature", "start_heater"]
    assert "stop_heater" not in commands[:-2]  # the skill leaves it on for the next steps (the run's safe stop ends it)


def test_a_probe_not_in_the_medium_is_reported(skill_runner):
    # the dish on the simulated hotplate is empty: the probe reads the air
    run = skill_runner("heat", {"temperature_c": "40 °C", "probe_check": "30 s"})
    assert run.status == "FAILURE" and "is the probe in the medium?" in run.message
    assert run.sim_time_s < 200


def test_heat_on_the_probe_holds_then_switches_off(skill_context, skill_runner):
    skill_context.backend = FakeBackend()
    run = skill_runner(
        "heat", {"temperature_c": "35 °C", "tolerance": "0.5 °C", "duration_s": "20 s"}, context=skill_context
    )
    assert run.status == "SUCCESS" and "held 20 s" in run.message
    heater = [e["command"] for e in run.of_kind("command") if "heater" in e["command"]]
    assert heater[:2] == ["start_heater", "stop_heater"]
    probe = [e for e in run.of_kind("reading") if e["quantity"] == "probe_temperature"]
    within = [e["t"] for e in probe if abs(e["value"] - 35) <= 0.5]
    assert probe[-1]["t"] - within[0] >= 20.0 - 1e-6


def test_heat_times_out_and_switches_the_heater_off(skill_context, skill_runner):
    backend = FakeBackend()
    backend.devices["hotplate"].tau_s = 1e6  # a heater that barely warms
    skill_context.backend = backend
    run = skill_runner("heat", {"temperature_c": "80 °C", "timeout": "30 s"}, context=skill_context)
    assert run.outcome.outcome == "aborted" and "timed out after 30" in run.outcome.reason
    assert not backend.devices["hotplate"].heating


def test_start_and_stop_heating_in_the_background(skill_context, skill_runner):
    backend = skill_context.backend = FakeBackend()
    run = skill_runner(
        "heat", {"temperature_c": "60 °C", "active": False, "stir_speed_rpm": 300}, context=skill_context
    )
    assert run.status == "SUCCESS" and run.sim_time_s < 0.05
    commands = [e["command"] for e in run.of_kind("command")]
    assert commands[:4] == ["set_temperature", "start_heater", "set_stir_speed", "start_stirrer"]
    run = skill_runner("heat", {"off": True}, context=skill_context)
    assert run.status == "SUCCESS" and not backend.devices["hotplate"].heating


def test_setpoints_beyond_the_lab_limits_are_refused_before_running(chembt_lab):
    from skills.heat import Heat

    with pytest.raises(InputError, match="above the vessel dish limit of 120"):
        Heat("heat", {"temperature_c": "130 °C", "vessel": "dish"}, SkillContext(lab=chembt_lab))
    with pytest.raises(InputError, match="'temperature_c'.*above the maximum 340"):
        Heat("heat", {"temperature_c": "400 °C"}, SkillContext(lab=chembt_lab))


def hot_plate_slow_probe(tau_s: float) -> FakeBackend:
    """A plate that gets hot at once and a probe in a medium that warms with time constant ``tau_s``."""
    backend = FakeBackend()
    plate = backend.devices["hotplate"]
    plate.tau_s = tau_s
    plate.read_plate_temperature = lambda: base.Reading(
        plate.setpoint + 30.0 if plate.heating else 22.0, "°C", True, 0.0
    )
    return backend


def test_a_dry_powder_that_keeps_warming_is_waited_for(skill_context, skill_runner):
    """A powder warms far more slowly than water (here 25 min time constant): no abort while the probe approaches."""
    skill_context.backend = hot_plate_slow_probe(1500.0)
    run = skill_runner("heat", {"temperature_c": "50 °C"}, max_sim_time_s=7200.0, context=skill_context)
    assert run.status == "SUCCESS", run.message
    assert run.sim_time_s > 3000.0  # far longer than the old fixed 300 s check allowed


def test_a_probe_that_does_not_move_or_would_take_too_long_is_a_clear_error(skill_context, skill_runner):
    skill_context.backend = hot_plate_slow_probe(1e7)
    run = skill_runner("heat", {"temperature_c": "50 °C"}, context=skill_context)
    assert run.status == "FAILURE" and "is the probe in the medium?" in run.message
    assert run.sim_time_s < 400.0
    skill_context.backend = hot_plate_slow_probe(30000.0)  # warming 0.05 °C/min: hours
    run = skill_runner("heat", {"temperature_c": "50 °C", "timeout": "1 h"}, context=skill_context)
    assert run.status == "FAILURE" and "beyond the heat-up's timeout" in run.message, run.message
    assert run.sim_time_s < 400.0


def test_a_powder_that_settles_short_of_the_setpoint_goes_on_with_the_heater_on(skill_context, skill_runner):
    """A dry powder on a plate at its regulation's limit: it warms most of the way, then stays a few °C short (a
    curve campaign's 38 g of KNO3 at 70 °C settled at 64.9 °C). Not a probe left out: the heat-up ends, heater on."""
    backend = skill_context.backend = hot_plate_slow_probe(300.0)
    plate = backend.devices["hotplate"]
    warm = plate.read_probe_temperature
    plate.read_probe_temperature = lambda: base.Reading(min(warm().value, 65.0), "°C", True, 0.0)
    run = skill_runner("heat", {"temperature_c": "70 °C"}, max_sim_time_s=7200.0, context=skill_context)
    assert run.status == "SUCCESS", run.message
    assert "settled at 65.0 °C" in run.message
    assert [e["probe_c"] for e in run.of_kind("heat_settled")] == [65.0]
    commands = [e["command"] for e in run.of_kind("command")]
    # left on for what follows: only the run's safe stop at the end switches it off
    assert commands[:2] == ["set_temperature", "start_heater"] and commands[2:] == [
        "stop_heater",
        "stop_stirrer",
        "stop",
    ]
