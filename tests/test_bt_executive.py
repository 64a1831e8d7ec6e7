"""The tick loop: done, failed, faulted and interrupted runs all end safe, with their record kept."""

import json

import numpy as np
import pytest

from chembt.bt.clock import SimClock, WallClock, clock_for
from chembt.bt.compiler import compile_plan
from chembt.bt.executive import Executive
from chembt.bt.record import RunRecord, read_events
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.plan import Action, Goal, Plan
from chembt.testing.fakes import FakeBackend, ScriptedSkill, line_trajectory


@pytest.fixture
def lab(chembt_lab):
    return chembt_lab


@pytest.fixture
def registry(chembt_registry):
    return chembt_registry


def run_plan(plan, lab, registry, tmp_path, backend=None, **kwargs):
    clear_blackboard()
    backend = backend or FakeBackend()
    context = SkillContext(backend=backend, lab=lab)
    root = compile_plan(plan, context, registry)
    record = RunRecord(tmp_path / "record")
    outcome = Executive(root, context, SimClock(backend), record, experiment=plan.experiment, **kwargs).run()
    summary = json.loads((tmp_path / "record" / "summary.json").read_text())
    return outcome, summary, read_events(tmp_path / "record"), backend


def plan_of(*items, name="test"):
    return Plan(name, "paper_lab", "panda7", 0, [Goal(0, "only step", list(items))])


def test_a_finished_run_reports_done_with_results_and_times(lab, registry, tmp_path):
    plan = plan_of(
        Action("heat", {"temperature_c": "40 °C", "tolerance": "1 °C"}),
        Action("wait", {"duration_s": "30 s"}),
        Action("scripted", {"script": "S"}),
    )
    outcome, summary, events, backend = run_plan(plan, lab, registry, tmp_path)
    assert outcome.outcome == "done" and outcome.exit_code == 0
    assert set(summary) == {"experiment", "outcome", "reason", "results", "sim_time_s", "wall_time_s"}
    assert (
        summary["experiment"] == "test" and summary["outcome"] == "done" and summary["results"] == {"scripted_ticks": 1}
    )
    assert summary["sim_time_s"] > 30 and summary["wall_time_s"] < summary["sim_time_s"]
    assert backend.steps == outcome.ticks - 1  # one control period per tick, none after the last
    times = [e["t"] for e in events]
    assert times == sorted(times)
    heat_readings = [e for e in events if e["kind"] == "reading" and e["device"] == "hotplate"]
    assert heat_readings and heat_readings[0]["quantity"] == "probe_temperature"  # regulated on the probe
    commands = [e["command"] for e in events if e["kind"] == "command" and e["device"] == "hotplate"]
    assert commands[:2] == ["set_temperature", "start_heater"]
    statuses = [(e["node"], e["status"]) for e in events if e["kind"] == "status"]
    assert ("wait 30 s", "RUNNING") in statuses and ("wait 30 s", "SUCCESS") in statuses
    assert events[-1]["kind"] == "run_end" and any(e["kind"] == "safe_stop" for e in events)
    assert not backend.devices["hotplate"].heating  # the run leaves the lab safe even when done


def test_a_failed_tree_aborts_safely_with_the_failing_skill_named(lab, registry, tmp_path):
    plan = plan_of(
        Action("stir", {"speed_rpm": "300 rpm", "continuous": True}), Action("scripted", {"script": "R R F"})
    )
    outcome, summary, events, backend = run_plan(plan, lab, registry, tmp_path)
    assert outcome.outcome == "aborted" and outcome.exit_code == 4
    assert "scripted R R F: step 3: F" in summary["reason"]
    assert backend.safe_stops == 1 and not backend.devices["hotplate"].stirring


def test_a_device_fault_mid_run_halts_safely_and_keeps_the_record(lab, registry, tmp_path):
    backend = FakeBackend()
    backend.fault_at = 12.0
    q0 = np.zeros(7)
    plan = plan_of(
        Action("heat", {"temperature_c": "50 °C", "duration_s": "5 min"}),
        Action("move", {}, line_trajectory(q0, q0 + 0.1)),
    )
    outcome, summary, events, backend = run_plan(plan, lab, registry, tmp_path, backend=backend)
    assert outcome.outcome == "aborted" and "DeviceError" in summary["reason"] and "link lost" in summary["reason"]
    hotplate = backend.devices["hotplate"]
    assert not hotplate.heating and not hotplate.stirring and backend.arm.stopped >= 1
    readings = [e for e in events if e["kind"] == "reading"]
    assert readings and readings[-1]["t"] >= 11.0  # everything up to the fault is in the record
    (fault,) = [e for e in events if e["kind"] == "fault"]
    assert fault["source"] == "skill"
    kinds = [e["kind"] for e in events]
    assert kinds.index("fault") < kinds.index("safe_stop") < kinds.index("run_end")
    # the interrupted heat skill was told (terminate INVALID) and switched its heater off itself
    assert [e for e in events if e["kind"] == "status" and e["node"].startswith("heat") and e["status"] == "INVALID"]


class QuiescentWhenStill(FakeBackend):
    """A backend that lets the executive tick slowly while its arm follows nothing."""

    idle_period = 0.1

    def __init__(self):
        super().__init__()
        self.periods = []

    def quiescent(self) -> bool:
        return not self.arm.is_following()

    def step(self, dt: float) -> None:
        self.periods.append((round(dt, 6), self.arm.is_following()))
        super().step(dt)


def test_a_quiescent_backend_is_ticked_at_its_idle_period_and_a_motion_at_the_control_period(lab, registry, tmp_path):
    q0 = np.zeros(7)
    plan = plan_of(
        Action("wait", {"duration_s": "30 s"}), Action("move", {}, line_trajectory(q0, q0 + 0.1, duration=1.0))
    )
    outcome, summary, events, backend = run_plan(plan, lab, registry, tmp_path, backend=QuiescentWhenStill())
    assert outcome.outcome == "done" and summary["sim_time_s"] >= 31.0
    assert {dt for dt, following in backend.periods if following} == {0.01}  # a motion is followed closely
    idle = [dt for dt, following in backend.periods if not following]
    assert idle.count(0.1) >= 290 and outcome.ticks < 500  # 30 s of waiting in ~300 ticks, not 3000


def test_ctrl_c_halts_safely(lab, registry, tmp_path):
    plan = plan_of(
        Action("stir", {"speed_rpm": "300 rpm", "continuous": True}),
        Action("heat", {"temperature_c": "30 °C"}),
        Action("scripted", {"script": "R R ^C"}),
    )
    outcome, summary, events, backend = run_plan(plan, lab, registry, tmp_path)
    assert outcome.outcome == "aborted" and summary["reason"] == "interrupted (Ctrl-C)"
    assert not backend.devices["hotplate"].stirring and not backend.devices["hotplate"].heating


def test_a_run_that_never_ends_is_stopped_at_its_time_limit(lab, registry, tmp_path):
    outcome, summary, _, _ = run_plan(
        plan_of(Action("scripted", {"script": "R"})), lab, registry, tmp_path, max_sim_time_s=2.0
    )
    assert outcome.outcome == "aborted" and "time limit of 2 s" in summary["reason"]
    assert 2.0 < outcome.sim_time_s < 2.1


def test_an_internal_error_still_halts_and_records_the_traceback(lab, registry, tmp_path, monkeypatch):
    monkeypatch.setattr(ScriptedSkill, "update", lambda self: 1 / 0)
    outcome, summary, events, backend = run_plan(plan_of(Action("scripted", {"script": "S"})), lab, registry, tmp_path)
    assert outcome.outcome == "aborted" and "internal error: ZeroDivisionError" in summary["reason"]
    assert backend.safe_stops == 1
    assert "Traceback" in [e for e in events if e["kind"] == "fault"][0]["traceback"]


def test_events_are_on_disk_before_the_run_ends(lab, registry, tmp_path):
    seen = {}

    class Peek:
        def update(self, executive):
            if executive.ticks == 50 and not seen:
                seen["lines"] = (tmp_path / "record" / "events.jsonl").read_text().splitlines()

        def close(self, outcome):
            pass

    run_plan(plan_of(Action("wait", {"duration_s": "1 s"})), lab, registry, tmp_path, view=Peek())
    assert any(json.loads(line)["kind"] == "status" for line in seen["lines"])


def test_plots_of_pours_and_turbidity(tmp_path):
    record = RunRecord(tmp_path)
    clock = type("C", (), {"t": 0.0, "now": lambda self: self.t})()
    record.clock = clock
    for i in range(20):
        clock.t = i * 0.5
        record.event("progress", node="pour water", skill="pour", run=1, done=min(i, 10.0), total=10.0, unit="g")
    for value in (180.0, 120.0, 60.0):
        clock.t += 10
        record.event("turbidity", value=value)
    paths = record.write_plots()
    assert [p.name for p in paths] == ["pour_curves.png", "turbidity.png"]
    assert all(p.stat().st_size > 1000 for p in paths)
    assert record.water_added_at([100.0]) == [10.0]


def test_clocks(tmp_path):
    import time

    backend = FakeBackend()
    sim = clock_for(backend)
    assert isinstance(sim, SimClock)
    start = time.monotonic()
    for _ in range(1000):
        sim.advance(0.01)
    assert (
        backend.clock.now() == pytest.approx(10.0) and time.monotonic() - start < 1.0
    )  # ten simulated seconds, no sleeping
    backend.real_time = True
    wall = clock_for(backend)
    assert isinstance(wall, WallClock)
    start = time.monotonic()
    for _ in range(5):
        wall.advance(0.01)
    assert time.monotonic() - start >= 0.045  # paced to real time
