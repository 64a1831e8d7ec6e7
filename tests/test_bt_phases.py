"""PhasedSkill: a skill that is a subtree of phases, each a status change, sharing state through its ports."""

from __future__ import annotations

import py_trees
import pytest
from py_trees.common import Status

from chembt.bt.clock import SimClock
from chembt.bt.decorators import Retry, leaves
from chembt.bt.executive import Executive
from chembt.bt.phases import Phase, PhasedSkill
from chembt.bt.record import RunRecord, read_events
from chembt.bt.skill import Param, SkillContext, SkillManifest
from chembt.testing.fakes import FakeBackend


class Count(Phase):
    """Counts ``n`` ticks onto the ``count`` port."""

    writes = ("count",)

    def initialise(self) -> None:
        self.set("count", 0)

    def update(self) -> Status:
        self.set("count", self.get("count") + 1)
        self.feedback_message = f"counted {self.get('count')}"
        return Status.SUCCESS if self.get("count") >= self.args["n"] else Status.RUNNING


class Check(Phase):
    """Succeeds when the count reached ``n``, and fails the first ``fail_first`` times it runs."""

    reads = ("count",)

    def __init__(self, name, skill):
        super().__init__(name, skill)
        self.runs = 0

    def update(self) -> Status:
        self.runs += 1
        if self.runs <= self.args["fail_first"]:
            self.feedback_message = f"not yet (run {self.runs})"
            return Status.FAILURE
        return Status.SUCCESS if self.get("count") == self.args["n"] else Status.FAILURE


class Counted(PhasedSkill):
    manifest = SkillManifest(
        name="counted",
        description="count, then check",
        parameters={
            "n": Param("integer", "ticks to count", default=3),
            "fail_first": Param("integer", "failures first", default=0),
        },
    )

    def phases(self):
        return [Count("count", self), Check("check", self)]


def run(root, context, tmp_path):
    return Executive(root, context, SimClock(context.backend), RunRecord(tmp_path / "rec")).run()


def test_each_phase_is_a_status_change_and_the_ports_are_the_nodes_own(tmp_path):
    context = SkillContext(backend=FakeBackend())
    skill = Counted("counted", {"n": 3}, context)
    other = Counted("counted", {"n": 2}, context)
    assert skill.namespace != other.namespace  # two nodes of one skill share no key
    root = py_trees.composites.Sequence("both", memory=True, children=[skill, other])
    assert leaves(root) == [skill, other]  # the skill is the leaf the framework sees (Retry, RefineBeforeGrasp)
    outcome = run(root, context, tmp_path)
    assert outcome.outcome == "done", outcome.reason
    assert skill.port("count") == 3 and other.port("count") == 2
    statuses = [(e["node"], e["status"]) for e in read_events(tmp_path / "rec") if e["kind"] == "status"]
    assert (
        statuses.index(("count", "SUCCESS"))
        < statuses.index(("check", "SUCCESS"))
        < statuses.index(("counted", "SUCCESS"))
    )
    assert skill.feedback_message == "counted 3"  # the skill says what its phases said


def test_a_failed_phase_fails_the_skill_and_a_retry_starts_it_afresh(tmp_path):
    backend = FakeBackend()
    context = SkillContext(backend=backend)
    skill = Counted("counted", {"n": 2, "fail_first": 1}, context)
    outcome = run(Retry("retry", skill, context, attempts=2), context, tmp_path)
    assert outcome.outcome == "done", outcome.reason
    assert skill.runs == 2 and skill.port("count") == 2  # the second attempt counted again from 0
    events = read_events(tmp_path / "rec")
    (retry,) = [e for e in events if e["kind"] == "retry"]
    assert "not yet (run 1)" in retry["reason"] and skill.feedback_message == "counted 2"  # each run says its own


def test_an_interrupted_skill_interrupts_its_running_phase():
    backend = FakeBackend()
    skill = Counted("counted", {"n": 1000}, SkillContext(backend=backend))
    skill.setup()
    for _ in range(3):
        skill.tick_once()
    assert skill.status == Status.RUNNING and skill.running_phase.name == "count"
    skill.stop(Status.INVALID)
    assert all(c.status == Status.INVALID for c in skill.children)
    with pytest.raises(LookupError):
        skill.phase(Retry)
    assert skill.phase(Count).name == "count"
