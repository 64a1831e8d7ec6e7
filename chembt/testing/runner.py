"""Run one skill (or any tree) through the real executive on a backend, for tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from chembt.bt.clock import SimClock
from chembt.bt.executive import Executive, RunOutcome
from chembt.bt.record import RunRecord, read_events
from chembt.bt.registry import discover
from chembt.bt.skill import Skill, SkillContext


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


def run_skill(context: SkillContext, skill, args: dict | None = None, record_dir: str | Path | None = None,
              max_sim_time_s: float = 600.0, trajectory=None, registry=None) -> SkillRun:
    """Build ``skill`` (a name from the registry, a Skill class, or a built node) and run it to its end."""
    if isinstance(skill, str):
        skill = (registry or discover()).get(skill).cls
    if isinstance(skill, type) and issubclass(skill, Skill):
        node = skill(skill.manifest.name, args or {}, context, trajectory=trajectory)
    else:
        node = skill
    record = RunRecord(record_dir)
    outcome = Executive(node, context, SimClock(context.backend), record, experiment=f"skill {node.name}",
                        max_sim_time_s=max_sim_time_s).run()
    events = read_events(record_dir) if record_dir is not None else []
    return SkillRun(node.status.name, node.feedback_message, outcome, events, node)
