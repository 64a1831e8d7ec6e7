"""The behaviour-tree executive: skill plugins, the plan-to-tree compiler, the tick loop.

Public API::

    from chembt.bt import Skill, SkillManifest, Param, Port, result_port, PddlBinding, SkillContext  # the plugin contract
    from chembt.bt import SceneBelief, SCENE_KEY                            # the scene as the run believes it
    from chembt.bt import discover, compile_plan, Executive, RunRecord, SimClock, WallClock
    registry = discover()                               # skills from the chembt.skills entry points
    root = compile_plan(plan, context, registry)        # py_trees tree (InputError lists every bad action)
    outcome = Executive(root, context, SimClock(backend), RunRecord("runs/x"), experiment=plan.experiment).run()
    outcome.outcome, outcome.reason, outcome.results, outcome.exit_code   # "done" | "aborted", ...

Modules: ``skill`` (Skill, SkillManifest, Param, Port, PddlBinding, SkillContext),
``belief`` (SceneBelief), ``protocols`` (the types of SkillContext's fields), ``registry`` (entry-point
discovery), ``compiler`` (Plan -> tree; unicode, dot and BehaviorTree.CPP XML),
``decorators`` (Retry, RefineBeforeGrasp, RepeatUntil, Timeout), ``clock`` (SimClock,
WallClock), ``executive`` (the tick loop and the safe halt), ``live`` (rich view, plain
lines), ``record`` (events.jsonl, summary.json, plots), ``following`` (trajectory
following and replanning shared by the motion skills), ``phases`` (PhasedSkill, Phase: a skill
whose phases are a subtree), ``btcpp`` (BehaviorTree.CPP XML trees loaded to run).
"""

from chembt.bt.belief import SCENE_KEY, SceneBelief
from chembt.bt.clock import SimClock, WallClock, clock_for
from chembt.bt.compiler import compile_plan, to_btcpp_xml, to_dot, to_unicode
from chembt.bt.executive import Executive, RunOutcome
from chembt.bt.record import RunRecord
from chembt.bt.registry import Registry, discover
from chembt.bt.skill import Param, PddlBinding, Port, Skill, SkillContext, SkillManifest, result_port

__all__ = [
    "Skill",
    "SkillManifest",
    "Param",
    "Port",
    "result_port",
    "PddlBinding",
    "SkillContext",
    "SceneBelief",
    "SCENE_KEY",
    "Registry",
    "discover",
    "compile_plan",
    "to_unicode",
    "to_dot",
    "to_btcpp_xml",
    "Executive",
    "RunOutcome",
    "RunRecord",
    "SimClock",
    "WallClock",
    "clock_for",
]
