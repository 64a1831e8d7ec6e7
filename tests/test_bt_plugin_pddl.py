"""A plugin brings a PDDL action and its skill together: its domain fragment is merged into the planner's
domain, the planner binds the action through the skill's manifest, and the plan runs in simulation.

The plugin (tests/plugins/chembt-demo-skills, ``let_stand``) mixes a vessel that stands on no stirrer by
letting it stand. The built-in domain has no way to make ``(stirred nacl_beaker)`` true (the beaker stands on
the table, ``stir`` needs a stirrer), so a plan for it exists only with the plugin's action.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from chembt.bt.clock import SimClock
from chembt.bt.compiler import compile_plan
from chembt.bt.executive import Executive
from chembt.bt.record import RunRecord, read_events
from chembt.bt.registry import discover
from chembt.bt.skill import PddlBinding, SkillContext
from chembt.errors import InputError, NoPlanError
from chembt.plan import Plan
from chembt.resources import domain_file, tree_file
from chembt.robots import load_robot
from chembt.sim import SimBackend
from chembt.tamp.goals import StepGoal
from chembt.tamp.pddl import Atom
from chembt.tamp.planner import DOMAIN, domain_with_fragments, plan_experiment
from chembt.world.layout import load_lab
from chembt.xdl import parse_file

PLUGIN = Path(__file__).parent / "plugins" / "chembt-demo-skills"
sys.path.insert(0, str(PLUGIN))
from chembt_demo_skills.stand import LetStand  # noqa: E402

LAB = tree_file("labs/paper_lab.yaml")


@pytest.fixture
def registry():
    registry = discover()
    registry.add(LetStand, package="chembt-demo-skills")
    return registry


def stand_goal(experiment, binding, names):
    """The goal of 'stir the salt's beaker for 20 s' (what a Stir step of it asks)."""
    return [
        StepGoal(
            0,
            "mix nacl_beaker for 20 s",
            [Atom("stirred", (names.name("vessel", "nacl_beaker"),))],
            "stir",
            {"duration_s": 20.0, "speed_rpm": 300.0},
            line=1,
        )
    ]


@pytest.fixture
def experiment(tmp_path):
    path = tmp_path / "stand.xdl"
    path.write_text(
        '<Synthesis><Hardware><Component id="nacl_beaker" type="beaker"/></Hardware>'
        '<Reagents><Reagent name="sodium chloride"/></Reagents>'
        '<Procedure><Wait time="20 s"/></Procedure></Synthesis>\n'
    )
    return parse_file(path)


def test_the_fragment_is_merged_into_the_domain(registry):
    domain = domain_with_fragments(domain_file(DOMAIN), registry)
    assert "let_stand" in domain.actions and domain.predicates["stood"] == 1
    assert {"pick", "pour", "observe_turbidity"} <= set(domain.actions)  # the base is all there
    assert "let_stand" not in domain_with_fragments(domain_file(DOMAIN), discover()).actions


def test_a_fragment_that_redefines_a_base_action_is_refused(registry, tmp_path):
    bad = tmp_path / "bad.pddl"
    bad.write_text("(:action wait :parameters () :precondition (and) :effect (waited))\n")

    class Bad(LetStand):
        manifest = replace(LetStand.manifest, name="bad", pddl=PddlBinding(fragment=str(bad)))

    registry.add(Bad, package="test")
    with pytest.raises(InputError, match="redefine the base domain's action.*wait"):
        domain_with_fragments(domain_file(DOMAIN), registry)


def test_without_the_plugin_there_is_no_plan(experiment):
    lab = load_lab(LAB)
    with pytest.raises(NoPlanError):
        plan_experiment(experiment, lab, "panda8", time_budget=20.0, goals_of=stand_goal)


def test_the_plugins_action_is_planned_and_run_in_simulation(registry, experiment, tmp_path):
    lab = load_lab(LAB)
    plan = plan_experiment(experiment, lab, "panda8", time_budget=60.0, registry=registry, goals_of=stand_goal)
    (action,) = plan.actions()
    assert action.name == "let_stand"
    assert action.args == {
        "vessel": "nacl_beaker",
        "duration_s": 20.0,
    }  # bound by the manifest; the step's time handed over
    plan = Plan.from_json(json.loads(json.dumps(plan.to_json())))  # as `chembt plan --out` writes it
    with SimBackend(lab, seed=0) as backend:
        context = SkillContext(backend=backend, robot=load_robot("panda8"), lab=lab)
        root = compile_plan(plan, context, registry)
        outcome = Executive(root, context, SimClock(backend), RunRecord(tmp_path / "rec"), experiment="stand").run()
    assert outcome.outcome == "done", outcome.reason
    assert outcome.results["stood_s"] == pytest.approx(20.0, abs=0.5)
    statuses = [e for e in read_events(tmp_path / "rec") if e["kind"] == "status" and e.get("skill") == "let_stand"]
    assert [e["status"] for e in statuses] == ["RUNNING", "SUCCESS"]


def test_a_goals_own_notes_stay_with_the_goal(registry, experiment):
    """Only the parameters the skill's manifest takes reach its action (a clearing goal's notes do not)."""

    def noted(experiment, binding, names):
        (goal,) = stand_goal(experiment, binding, names)
        goal.action, goal.params = "let_stand", {"duration_s": 5.0, "clears_the_way_to": "sucrose_beaker"}
        return [goal]

    plan = plan_experiment(experiment, load_lab(LAB), "panda8", time_budget=60.0, registry=registry, goals_of=noted)
    assert [(a.name, a.args) for a in plan.actions()] == [("let_stand", {"vessel": "nacl_beaker", "duration_s": 5.0})]
