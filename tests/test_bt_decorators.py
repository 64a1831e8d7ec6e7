"""Retry, RefineBeforeGrasp, RepeatUntil and Timeout, ticked on a run clock."""

import numpy as np
import pytest
from py_trees.common import Status

from chembt.bt.belief import current
from chembt.bt.clock import SimClock
from chembt.bt.decorators import RefineBeforeGrasp, RepeatUntil, Retry, Timeout
from chembt.bt.executive import Executive
from chembt.bt.record import RunRecord
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.resources import tree_file
from chembt.testing.fakes import FakeBackend, ScriptedSkill
from chembt.world.layout import load_lab


@pytest.fixture
def context():
    clear_blackboard()
    return SkillContext(backend=FakeBackend())


def scripted(context, script, name="s"):
    return ScriptedSkill(name, {"script": script}, context)


def tick(node, n=1):
    for _ in range(n):
        node.tick_once()
    return node.status


def test_retry_replans_between_attempts_and_costs_a_tick(context):
    skill = scripted(context, "F F S")
    retry = Retry("retry", skill, context, attempts=3)
    assert tick(retry) == Status.RUNNING and skill.replans == 1
    assert tick(retry) == Status.RUNNING and skill.replans == 2
    assert tick(retry) == Status.SUCCESS


def test_retry_gives_up_after_its_attempts_with_the_reason(context):
    skill = scripted(context, "F")
    retry = Retry("retry", skill, context, attempts=2)
    assert tick(retry, 2) == Status.FAILURE
    assert "failed 2 of 2 attempts" in retry.feedback_message and "s: step 2: F" in retry.feedback_message
    with pytest.raises(ValueError):
        Retry("r", scripted(context, "S"), context, attempts=0)


def test_repeat_until_runs_rounds_until_the_condition_holds(context):
    body = scripted(context, "S", "body")
    until = scripted(context, "F F S", "until")
    loop = RepeatUntil("loop", [body], until, context, max_iterations=5)
    statuses = [tick(loop) for _ in range(3)]
    # each round: body then until in one tick (both succeed/fail at once); a failed round costs one tick
    assert statuses == [Status.RUNNING, Status.RUNNING, Status.SUCCESS]
    assert loop.iteration == 3 and body.position == 3


def test_repeat_until_stops_at_its_maximum(context):
    loop = RepeatUntil(
        "loop", [scripted(context, "S", "body")], scripted(context, "F", "until"), context, max_iterations=3
    )
    statuses = [tick(loop) for _ in range(3)]
    assert statuses == [Status.RUNNING, Status.RUNNING, Status.FAILURE]
    assert "not met after 3 rounds" in loop.feedback_message


def test_a_failing_body_is_a_failure_not_another_round(context):
    until = scripted(context, "S", "until")
    loop = RepeatUntil("loop", [scripted(context, "F", "body")], until, context, max_iterations=5)
    assert tick(loop) == Status.FAILURE
    assert until.position == 0 and "round 1 failed" in loop.feedback_message


def test_timeout_runs_on_the_run_clock_not_the_wall(context):
    backend = context.backend
    skill = scripted(context, "R")
    timeout = Timeout("timeout", skill, context, duration_s=2.0)
    assert tick(timeout) == Status.RUNNING
    backend.step(1.5)
    assert tick(timeout) == Status.RUNNING
    backend.step(1.0)
    assert tick(timeout) == Status.FAILURE
    assert "timed out after 2.5 s" in timeout.feedback_message
    assert skill.terminated[-1] == "INVALID"  # the child was interrupted, so it could leave hardware safe


class _Look:
    """A look in progress: running for a few ticks, then a pose."""

    def __init__(self, pose, ticks=3):
        self.pose, self.left = pose, ticks

    def tick(self):
        self.left -= 1
        return "running" if self.left > 0 else "success"


@pytest.fixture
def lab():
    return load_lab(tree_file("labs/paper_lab.yaml"))


def _shifted(lab, vessel, dx):
    pose = np.array(lab.vessels[vessel].pose, dtype=float)
    pose[0, 3] += dx
    return pose


@pytest.mark.parametrize(
    "dx, outcome, replans, status",
    [
        (0.0005, "unchanged", 0, Status.SUCCESS),
        (0.02, "replanned", 1, Status.SUCCESS),
        (0.09, "out_of_bounds", 0, Status.FAILURE),
    ],
)
def test_refine_before_grasp_replans_within_bounds_and_refuses_beyond(context, lab, dx, outcome, replans, status):
    events = []
    context.lab = lab
    context.record = type("R", (), {"event": lambda self, kind, **f: events.append((kind, f))})()
    context.perception = lambda vessel: _shifted(lab, vessel, dx)
    grasp = scripted(context, "S")
    node = RefineBeforeGrasp("refine", grasp, context, vessel="dish", tolerance_m=0.002, bound_m=0.05)
    assert tick(node) == status
    assert grasp.replans == replans
    (refine,) = [f for k, f in events if k == "refine"]
    assert refine["outcome"] == outcome and refine["shift_m"] == pytest.approx(dx)
    if status == Status.SUCCESS:
        belief = current()
        assert np.allclose(belief.pose("dish"), _shifted(lab, "dish", dx)) and belief.source("dish") == "perception"
    else:
        assert grasp.position == 0  # never grasped at a guess


def test_refine_before_grasp_ticks_a_look_then_grasps(context, lab):
    context.lab = lab
    context.perception = lambda vessel: _Look(_shifted(lab, vessel, 0.01), ticks=3)
    grasp = scripted(context, "S")
    node = RefineBeforeGrasp("refine", grasp, context, vessel="dish")
    assert [tick(node) for _ in range(3)] == [Status.RUNNING, Status.RUNNING, Status.SUCCESS]
    assert grasp.position == 1 and grasp.replans == 1


def test_refine_before_grasp_without_perception_grasps_as_planned(context):
    grasp = scripted(context, "S")
    node = RefineBeforeGrasp("refine", grasp, context, vessel="dish")
    assert tick(node) == Status.SUCCESS and "no perception" in node.feedback_message


def test_decorators_compose_in_a_run(context, tmp_path):
    """Retry around Timeout: the first attempt times out on the sim clock, the second succeeds."""
    skill = scripted(context, " ".join(["R"] * 300 + ["S"]))
    root = Retry("retry", Timeout("timeout", skill, context, duration_s=1.0), context, attempts=3)
    outcome = Executive(root, context, SimClock(context.backend), RunRecord(tmp_path)).run()
    assert outcome.outcome == "done"
    assert outcome.sim_time_s == pytest.approx(3.0)  # 301 scripted ticks at 10 ms
    from chembt.bt.record import read_events

    kinds = [e["kind"] for e in read_events(tmp_path)]
    assert kinds.count("timeout") == 2 and kinds.count("retry") == 2


def test_the_reason_follows_the_failing_path(context, tmp_path):
    """A stale failure elsewhere (an accepted observation) is not the reason; an exhausted loop says so."""
    import py_trees

    observation = py_trees.decorators.FailureIsSuccess(name="observe", child=scripted(context, "F", "reference"))
    loop = RepeatUntil(
        "until clear", [scripted(context, "S", "body")], scripted(context, "F", "until"), context, max_iterations=2
    )
    root = py_trees.composites.Sequence("run", memory=True, children=[observation, loop])
    outcome = Executive(root, context, SimClock(context.backend), RunRecord(tmp_path)).run()
    assert outcome.outcome == "aborted"
    assert (
        outcome.reason.startswith("until clear: condition not met after 2 rounds")
        and "(last: step 2: F)" in outcome.reason
    )
