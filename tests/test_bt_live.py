"""The live view (rich, on a terminal) and the plain progress lines (anywhere else)."""

import io

from rich.console import Console

from chembt.bt.clock import SimClock
from chembt.bt.compiler import compile_plan
from chembt.bt.executive import Executive
from chembt.bt.live import LiveView, PlainProgress, make_view
from chembt.bt.record import RunRecord
from chembt.bt.registry import discover
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.plan import Action, Goal, Loop, Plan
from chembt.testing.fakes import FakeBackend, ScriptedSkill


def plan():
    return Plan("live test", "paper_lab", "panda7", 0, [
        Goal(0, "stir", [Action("stir", {"speed_rpm": 300, "duration_s": 40})]),
        Goal(1, "until clear", [Loop([Action("wait", {"duration_s": 2})], Action("scripted", {"script": "F S"}), 5, name="dissolve")]),
    ])


def build():
    clear_blackboard()
    registry = discover()
    registry.add(ScriptedSkill, package="tests")
    backend = FakeBackend()
    context = SkillContext(backend=backend)
    return compile_plan(plan(), context, registry), context, backend


def test_plain_lines_tell_the_story(tmp_path):
    root, context, backend = build()
    out = io.StringIO()
    Executive(root, context, SimClock(backend), RunRecord(tmp_path), view=PlainProgress(root, out)).run()
    lines = out.getvalue().splitlines()
    assert lines[0].endswith("step 0: stir")
    assert any("stir 300 rpm 40 s: 10.0/40.0 s" in line for line in lines)  # a line at each quarter
    assert any("scripted F S: condition not met yet" in line for line in lines)
    assert any("condition not met yet (round 1 of at most 5)" in line for line in lines)
    assert any("scripted F S: condition met" in line for line in lines)
    assert lines[-1].split("] ", 1)[1].startswith("done: every step finished")


def test_the_live_view_draws_statuses_messages_and_bars():
    root, context, backend = build()
    buffer = io.StringIO()
    view = LiveView(root, console=Console(file=buffer, force_terminal=True, width=120, color_system=None))
    root.tick_once()
    for _ in range(1500):  # 15 s into the stir
        backend.step(0.01)
        root.tick_once()

    frame = Console(file=io.StringIO(), width=120, color_system=None)
    view.sim_time = backend.clock.now()
    frame.print(view.render())
    text = frame.file.getvalue()
    assert "▶ live test" in text and "▶ step 0: stir" in text and "· step 1: until clear" in text
    assert "stir 300 rpm 40 s" in text and "15.0/40.0 s" in text and "━" in text  # the progress bar
    view.update(type("E", (), {"clock": backend.clock})())  # draws in place on the terminal
    view.live.stop()
    assert "15.0/40.0 s" in buffer.getvalue()


def test_make_view_falls_back_to_plain_lines_without_a_terminal():
    root, _, _ = build()
    assert isinstance(make_view(root, live=True, stream=io.StringIO()), PlainProgress)
    assert isinstance(make_view(root, live=False, stream=io.StringIO()), PlainProgress)
