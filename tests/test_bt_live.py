"""The live view (rich, on a terminal) and the plain progress lines (anywhere else)."""

import io

import py_trees
from py_trees.common import Status
from rich.console import Console

from chembt.bt.clock import SimClock
from chembt.bt.compiler import compile_plan
from chembt.bt.decorators import Retry, Timeout
from chembt.bt.executive import Executive
from chembt.bt.live import LiveView, PlainProgress, make_view
from chembt.bt.record import RunRecord
from chembt.bt.registry import discover
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.plan import Action, Goal, Loop, Plan
from chembt.testing.fakes import FakeBackend, ScriptedSkill


def plan():
    return Plan(
        "live test",
        "paper_lab",
        "panda7",
        0,
        [
            Goal(0, "stir", [Action("stir", {"speed_rpm": 300, "duration_s": 40})]),
            Goal(
                1,
                "until clear",
                [Loop([Action("wait", {"duration_s": 2})], Action("scripted", {"script": "F S"}), 5, name="dissolve")],
            ),
        ],
    )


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


def decorated_tree(context, registry):
    """A run's shape: a finished step, a running step of retry > timeout > skill with a long name, a step to come."""
    long_name = "scripted " + "a very long node name that runs to a whole XDL line " * 3
    skill = ScriptedSkill(long_name, {"script": "R " * 400 + "S"}, context)
    step1 = py_trees.composites.Sequence(
        "step 1: move the dish",
        memory=True,
        children=[Retry("retry x3", Timeout("timeout 18 s", skill, context, duration_s=18.0), context, attempts=3)],
    )
    step0 = py_trees.composites.Sequence(
        "step 0: quick", memory=True, children=[ScriptedSkill("scripted quick", {"script": "R S"}, context)]
    )
    step2 = py_trees.composites.Sequence(
        "step 2: " + "later " * 20, memory=True, children=[ScriptedSkill("scripted later", {"script": "S"}, context)]
    )
    return py_trees.composites.Sequence("experiment", memory=True, children=[step0, step1, step2])


def test_the_live_view_draws_each_node_once_and_folds_what_is_not_running():
    clear_blackboard()
    backend = FakeBackend()
    context = SkillContext(backend=backend)
    root = decorated_tree(context, discover())
    view = LiveView(
        root, console=Console(file=io.StringIO(), force_terminal=True, width=80, height=30, color_system=None)
    )
    executive = type("E", (), {"clock": backend.clock})()
    for _ in range(300):  # 3 s: step 0 done, step 1's skill running under its retry and timeout
        root.tick_once()
        for node in root.iterate():
            view.on_status(node, backend.clock.now())
        view.update(executive)
        backend.step(0.01)
    view.live.stop()
    assert root.children[1].status == Status.RUNNING
    screen = Console(width=80, height=30, record=True, file=io.StringIO(), color_system=None)
    screen.print(view.render())
    text = screen.export_text()
    lines = text.splitlines()
    assert len(lines) == 7, text  # root, finished step, running step + retry + timeout + skill, step to come
    assert text.count("retry x3") == 1 and text.count("timeout 18 s") == 1 and text.count("scripted a very long") == 1
    assert lines[1].lstrip("├─└│ ").startswith("✓ step 0: quick  done in 0.0 s")  # one line: outcome and time
    assert "scripted quick" not in text  # a finished step is folded
    assert "· step 2: later" in text and "scripted later" not in text  # a step to come is one line
    assert all(len(line) <= 80 for line in lines), lines
    assert any(line.rstrip().endswith("…") and "a very long" in line for line in lines)  # cut to the width
    assert "▶ experiment" in lines[0] and "t = 3.0 s" in lines[0]


def test_a_progress_bar_fits_a_narrow_terminal():
    root, context, backend = build()
    view = LiveView(root, console=Console(file=io.StringIO(), force_terminal=True, width=50, color_system=None))
    root.tick_once()
    for _ in range(1500):
        backend.step(0.01)
        root.tick_once()
    view.live.stop()
    screen = Console(width=50, height=30, record=True, file=io.StringIO(), color_system=None)
    screen.print(view.render())
    lines = screen.export_text().splitlines()
    assert all(len(line) <= 50 for line in lines), lines
    assert any("15.0/40.0 s" in line for line in lines)
