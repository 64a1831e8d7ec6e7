"""XDL steps -> intermediate goals (the paper's algorithm 1, line 1)."""

from __future__ import annotations

import pytest

from chembt.errors import InputError
from chembt.resources import tree_file
from chembt.tamp.goals import LoopGoal, Names, StepGoal, goals_from_experiment
from chembt.tamp.pddl import Atom
from chembt.world.binding import bind
from chembt.world.layout import load_lab
from chembt.xdl import parse_file, parse_string


@pytest.fixture(scope="module")
def lab():
    return load_lab(tree_file("labs/paper_lab.yaml"))


def goals_of(experiment, lab):
    return goals_from_experiment(experiment, bind(experiment, lab), Names())


def test_solubility_is_a_pour_then_a_loop(lab):
    goals = goals_of(parse_file(tree_file("solubility_nacl.xdl")), lab)
    assert [type(g) for g in goals] == [StepGoal, StepGoal, StepGoal, LoopGoal]
    before, solid, after, loop = goals
    assert solid.atoms == [Atom("added", ("r_sodium_chloride", "dish")), Atom("handempty")]
    # the solid's stock is weighed on the balance before and after its pour
    assert [g.action for g in (before, after)] == ["weigh", "weigh"]
    assert before.atoms == after.atoms == [Atom("weighed", ("nacl_beaker",)), Atom("handempty")]
    assert before.params == {"key": "solid:sodium chloride:before"} and after.params == {"key": "solid:sodium chloride:after"}
    assert Atom("puton", ("nacl_beaker", "balance")) in before.focus and not after.focus  # read where the pour left it
    assert before.weighing is solid.weighing is after.weighing
    assert solid.weighing.balance == "balance" and solid.weighing.stock == "nacl_beaker"
    assert solid.params == {"reagent": "sodium chloride", "target_g": 12.0}
    assert Atom("pourable", ("nacl_beaker", "dish")) in solid.focus
    water, stir = loop.body
    assert water.params["target_ml"] == 4.0 and water.params["target_g"] == pytest.approx(4 * 0.998)
    assert stir.action == "stir" and stir.params == {"speed_rpm": 300.0, "duration_s": 60.0}
    assert loop.until.action == "observe_turbidity" and loop.until.params["threshold"] == pytest.approx(0.02)
    # the observation carries what the solubility procedure needs to compute its result
    # (the solute's mass is what the pour measured, not the XDL's figure: the skill reads it from /pours/total)
    assert loop.until.params["solute"] == "sodium chloride" and "solute_g" not in loop.until.params
    assert loop.until.params["water_source"] == "water_beaker"
    assert loop.max_iterations == 40


def test_recrystallisation_heats_stops_and_waits(lab):
    goals = goals_of(parse_file(tree_file("recrystallization_alum.xdl")), lab)
    kinds = [g.action if isinstance(g, StepGoal) else "loop" for g in goals]
    # the water is poured by the dish's scale; the alum (AddSolid) weighed by difference around its pour
    assert kinds == ["pour", "heat", "weigh", "pour", "weigh", "loop", "heat", "heat", "loop"]
    assert goals[0].weighing is None and goals[3].weighing.reagent == "potassium alum"
    assert goals[1].params["temperature_c"] == 60.0 and goals[1].params["active"] is True
    assert goals[6].params == {"off": True}
    assert goals[7].params["active"] is False and goals[7].params["temperature_c"] == 30.0
    assert goals[8].body[0].action == "wait" and goals[8].body[0].params["duration_s"] == 120.0


def test_recrystallisation_loops_observe_hot_then_cooling(lab):
    """The phase and the stop condition of each observation follow the heat steps around it."""
    goals = goals_of(parse_file(tree_file("recrystallization_alum.xdl")), lab)
    dissolve, crystals = goals[5].until.params, goals[8].until.params
    assert (dissolve["procedure"], dissolve["phase"], dissolve["until"]) == ("recrystallisation", "hot", "dissolved")
    assert (crystals["procedure"], crystals["phase"], crystals["until"]) == ("recrystallisation", "cooling", "crystals")


def test_a_lower_setpoint_cools_and_an_unheated_loop_is_plain(lab):
    xdl = """<Synthesis><Hardware><Component id="dish" type="petri_dish"/></Hardware>
    <Reagents><Reagent name="water"/></Reagents><Procedure>
    <Repeat><Stir vessel="dish" time="10 s"/><Monitor vessel="dish" quantity="turbidity"/></Repeat>
    <HeatChillToTemp vessel="dish" temp="50 °C"/>
    <HeatChillToTemp vessel="dish" temp="25 °C"/>
    <Repeat><Wait time="10 s"/><Monitor vessel="dish" quantity="turbidity"/></Repeat>
    </Procedure></Synthesis>"""
    goals = goals_of(parse_string(xdl, source="cool.xdl"), lab)
    assert goals[0].until.params["procedure"] == "none" and "phase" not in goals[0].until.params
    assert goals[3].until.params["phase"] == "cooling" and goals[3].until.params["until"] == "crystals"


def test_repeat_with_count_is_unrolled(lab):
    xdl = """<Synthesis><Hardware><Component id="dish" type="petri_dish"/></Hardware>
    <Reagents><Reagent name="water"/></Reagents><Procedure>
    <Repeat repeats="3"><Stir vessel="dish" time="10 s"/></Repeat></Procedure></Synthesis>"""
    goals = goals_of(parse_string(xdl, source="count.xdl"), lab)
    assert len(goals) == 3 and all(g.action == "stir" for g in goals)


def test_steps_the_bench_cannot_do_are_errors_at_their_line(lab):
    xdl = """<Synthesis><Hardware><Component id="dish" type="petri_dish"/></Hardware>
    <Reagents><Reagent name="water"/></Reagents><Procedure>
    <Stir vessel="dish" time="10 s"/>
    <Evaporate vessel="dish" pressure="50 mbar" time="10 min"/></Procedure></Synthesis>"""
    experiment = parse_string(xdl, source="evap.xdl")
    with pytest.raises(InputError) as info:
        goals_of(experiment, lab)
    message = str(info.value)
    assert "evap.xdl:4" in message and "Evaporate: paper_lab has no rotary evaporator" in message


def test_names_are_pddl_names():
    names = Names()
    assert names.name("reagent", "sodium chloride") == "r_sodium_chloride"
    assert names.name("vessel", "2nd Beaker") == "v_2nd_beaker"
    assert names.name("vessel", "2nd-beaker") == "v_2nd_beaker_2"
    assert names.ident("v_2nd_beaker_2") == "2nd-beaker"


def test_a_lab_without_a_balance_weighs_the_solid_by_its_pour(lab):
    import copy

    bare = copy.copy(lab)
    bare.devices = {k: d for k, d in lab.devices.items() if "balance" not in d.roles}
    goals = goals_of(parse_file(tree_file("solubility_nacl.xdl")), bare)
    assert [type(g) for g in goals] == [StepGoal, LoopGoal] and goals[0].action == "pour"
    weighing = goals[0].weighing
    assert weighing.balance is None and "has no balance" in weighing.why
    assert weighing.summary(Names())["by"].startswith("pour reading")


def test_a_solid_added_inside_a_loop_is_not_weighed_by_difference(lab):
    xdl = """<Synthesis><Hardware><Component id="dish" type="petri_dish"/></Hardware>
    <Reagents><Reagent name="sodium chloride" solid="true"/><Reagent name="water"/></Reagents><Procedure>
    <Repeat repeats="2"><AddSolid vessel="dish" reagent="sodium chloride" mass="1 g"/></Repeat></Procedure></Synthesis>"""
    goals = goals_of(parse_string(xdl, source="loop.xdl"), lab)
    assert [g.action for g in goals] == ["pour", "pour"]
