"""Run one skill (or any tree) through the real executive on a backend, for tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from chembt.bt.clock import SimClock
from chembt.bt.compiler import Compiler
from chembt.bt.decorators import leaves
from chembt.bt.executive import Executive, RunOutcome
from chembt.bt.record import RunRecord, read_events
from chembt.bt.registry import Registry, SkillEntry, discover
from chembt.bt.skill import Skill, SkillContext
from chembt.plan import Action


@dataclass
class SkillRun:
    """What a skill did: its final status and message, the run's outcome and its events."""

    status: str  # SUCCESS | FAILURE | INVALID (interrupted)
    message: str
    outcome: RunOutcome
    events: list[dict]
    node: object

    @property
    def sim_time_s(self) -> float:
        return self.outcome.sim_time_s

    def of_kind(self, kind: str) -> list[dict]:
        return [e for e in self.events if e.get("kind") == kind]


def run_skill(
    context: SkillContext,
    skill,
    args: dict | None = None,
    record_dir: str | Path | None = None,
    max_sim_time_s: float = 600.0,
    trajectory=None,
    registry=None,
) -> SkillRun:
    """Run ``skill`` (a registered name, a Skill class, or a built tree) to its end.

    A name or class is built and decorated exactly as the compiler does for a plan action
    (Retry, RefineBeforeGrasp, Timeout), so what passes here behaves the same in a run.
    """
    registry = registry or discover()
    if isinstance(skill, type) and issubclass(skill, Skill):
        entry = registry.find(skill.manifest.name)
        if entry is None or entry.cls is not skill:
            registry = Registry(dict(registry.entries), list(registry.problems))
            registry.entries[skill.manifest.name] = SkillEntry(skill.manifest.name, skill, skill.package or "test", "")
        skill = skill.manifest.name
    if isinstance(skill, str):
        root = Compiler(context, registry).action_node(Action(skill, dict(args or {}), trajectory), where="test")
        node = leaves(root)[-1]
    else:
        root = node = skill
    record = RunRecord(record_dir)
    outcome = Executive(
        root, context, SimClock(context.backend), record, experiment=f"skill {node.name}", max_sim_time_s=max_sim_time_s
    ).run()
    events = read_events(record_dir) if record_dir is not None else []
    return SkillRun(node.status.name, node.feedback_message, outcome, events, node)
