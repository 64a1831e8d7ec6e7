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
    assert before.params == {"key": "solid:sodium chloride:before"} and after.params == {
        "key": "solid:sodium chloride:after"
    }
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
    assert loop.max_iterations == 80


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


BENCH = """<Synthesis><Hardware><Component id="dish" type="petri_dish"/><Component id="water_beaker" type="beaker"/></Hardware>
<Reagents>{reagents}</Reagents><Procedure>
{steps}
</Procedure></Synthesis>"""
WATER = '<Reagent name="water" density="0.998 g/mL"/>'


def bench_goals(lab, steps, reagents=WATER):
    return goals_of(parse_string(BENCH.format(reagents=reagents, steps=steps), source="bench.xdl"), lab)


def kinds(goals):
    return [g.action if isinstance(g, StepGoal) else "loop" for g in goals]


def test_transfer_pours_vessel_to_vessel_by_volume_or_mass(lab):
    by_volume, by_mass = bench_goals(
        lab,
        '<Transfer from_vessel="water_beaker" to_vessel="dish" volume="5 mL"/>\n'
        '<Transfer from_vessel="water_beaker" to_vessel="dish" amount="3 g"/>',
    )
    assert by_volume.action == "pour" and by_volume.params == {
        "reagent": "water",
        "target_ml": 5.0,
        "target_g": pytest.approx(4.99),
    }
    assert by_volume.atoms == [Atom("added", ("r_water", "dish")), Atom("handempty")]
    assert Atom("pourable", ("water_beaker", "dish")) in by_volume.focus
    assert by_mass.params == {"reagent": "water", "target_g": 3.0}


def test_transfer_from_a_vessel_pours_what_was_poured_into_it(lab):
    import copy
    import dataclasses

    carried = copy.copy(lab)  # a dish that may be carried (the paper's may not: max_carry 0 mL)
    carried.vessels = dict(lab.vessels, dish=dataclasses.replace(lab.vessels["dish"], max_carry_ml=50.0))
    salt = '<Reagent name="sodium chloride" solid="true"/>'
    *_, back = bench_goals(
        carried,
        '<AddSolid vessel="dish" reagent="sodium chloride" mass="1 g"/>\n'
        '<Add vessel="dish" reagent="water" volume="5 mL"/>\n'
        '<Transfer from_vessel="dish" to_vessel="water_beaker" volume="2 mL"/>',
        WATER + salt,
    )
    assert (
        back.params["reagent"] == "water" and Atom("pourable", ("dish", "water_beaker")) in back.focus
    )  # the liquid, not the salt


@pytest.mark.parametrize(
    "reagent, add, expected",
    [
        ('<Reagent name="potassium alum" solid="true" molecular_weight="474.39 g/mol"/>',
         '<AddSolid vessel="dish" reagent="potassium alum" amount="2 mmol"/>', {"target_g": pytest.approx(0.94878)}),
        ('<Reagent name="potassium alum" solid="true" molecular_weight="474.39 g/mol"/>',
         '<AddSolid vessel="dish" reagent="potassium alum" mol="2 mmol"/>', {"target_g": pytest.approx(0.94878)}),
        ('<Reagent name="water" density="0.998 g/mL" molecular_weight="18.015 g/mol"/>',
         '<Add vessel="dish" reagent="water" amount="100 mmol"/>', {"target_g": pytest.approx(1.8015)}),
        ('<Reagent name="water" concentration="2 M"/>',
         '<Add vessel="dish" reagent="water" amount="10 mmol"/>', {"target_ml": 5.0, "target_g": pytest.approx(4.99)}),
        ('<Reagent name="water" density="1.2 g/mL"/>', '<Add vessel="dish" reagent="water" volume="5 mL"/>',
         {"target_ml": 5.0, "target_g": pytest.approx(6.0)}),
        ('<Reagent name="water"/>', '<Add vessel="dish" reagent="water" mass="3 g"/>', {"target_g": 3.0}),
    ],
    ids=["solid-mmol", "solid-mol-xdl1", "liquid-mmol", "solution-mmol", "volume-density", "mass"],
)  # fmt: skip
def test_additions_by_mass_volume_or_amount(lab, reagent, add, expected):
    pours = [g for g in bench_goals(lab, add, reagent) if g.action == "pour"]
    assert len(pours) == 1 and {k: v for k, v in pours[0].params.items() if k != "reagent"} == expected


@pytest.mark.parametrize(
    "add, message",
    [
        ('<Add vessel="dish" reagent="water" amount="2 eq"/>', "needs the amount one equivalent stands for"),
        ('<Add vessel="dish" reagent="water" amount="2 mmol"/>', "declare its molecular_weight"),
    ],
)
def test_an_amount_that_cannot_be_weighed_is_an_error_at_its_line(lab, add, message):
    with pytest.raises(InputError) as info:
        bench_goals(lab, add)
    assert "bench.xdl:3" in str(info.value) and message in str(info.value)


def test_dissolve_pours_heats_when_hot_and_stirs(lab):
    cold = bench_goals(
        lab, '<Dissolve vessel="dish" solvent="water" volume="10 mL" time="2 min" stir_speed="300 rpm"/>'
    )
    assert kinds(cold) == ["pour", "stir"] and cold[1].params == {"speed_rpm": 300.0, "duration_s": 120.0}
    hot = bench_goals(lab, '<Dissolve vessel="dish" solvent="water" volume="10 mL" temp="50 °C" time="60 s"/>')
    assert kinds(hot) == ["pour", "heat", "stir"]
    assert hot[1].params == {"temperature_c": 50.0, "active": True, "stir_speed_rpm": 400.0}  # ChemputerXDL's 400 rpm
    assert all(g.line == 3 for g in hot)


def test_heat_steps_and_stir_steps(lab):
    goals = bench_goals(
        lab,
        '<StartHeatChill vessel="dish" temp="40 °C"/>\n<HeatChill vessel="dish" temp="45 °C" time="5 min"/>\n'
        '<HeatChillToTemp vessel="dish" temp="50 °C" stir="false"/>\n<StopHeatChill vessel="dish"/>\n'
        '<StartStir vessel="dish"/>\n<Stir vessel="dish" time="30 s"/>\n<StopStir vessel="dish"/>\n<Wait time="10 s"/>',
    )
    start, hold, to_temp, stop, start_stir, stir, stop_stir, wait = goals
    assert start.params == {"temperature_c": 40.0, "active": False}  # goes on at once
    assert hold.params == {"temperature_c": 45.0, "active": True, "stir_speed_rpm": 250.0, "duration_s": 300.0}
    assert to_temp.params == {"temperature_c": 50.0, "active": True} and stop.params == {"off": True}
    assert start_stir.params == {"speed_rpm": 250.0, "continuous": True} and stop_stir.params == {"stop": True}
    assert stir.params == {"speed_rpm": 250.0, "duration_s": 30.0} and wait.params == {"duration_s": 10.0}
    assert [g.atoms[0].predicate for g in goals] == ["heated"] * 4 + ["stirred"] * 3 + ["waited"]


def test_recrystallize_heats_until_dissolved_cools_and_watches_the_crystals(lab):
    goals = bench_goals(
        lab,
        '<Recrystallize vessel="dish" solvent="water" solvent_volume="10 mL" dissolve_temp="60 °C" '
        'crystallize_temp="30 °C" time="20 min"/>',
    )
    assert kinds(goals) == ["observe_turbidity", "pour", "heat", "loop", "heat", "heat", "loop"]
    reference, pour, heat, dissolving, off, cool, crystals = goals
    # the solid looked at before solvent and heat: the turbid level "dissolved hot" is judged against
    assert reference.params["procedure"] == "recrystallisation" and reference.params["phase"] == "heating"
    assert "until" not in reference.params
    assert pour.params["target_ml"] == 10.0 and heat.params["temperature_c"] == 60.0
    assert dissolving.body[0].action == "stir" and dissolving.until.params["until"] == "dissolved"
    assert dissolving.until.params["phase"] == "hot" and dissolving.until.params["threshold"] == 0.02
    assert off.params == {"off": True} and cool.params == {"temperature_c": 30.0, "active": False}
    assert crystals.body[0].action == "wait" and crystals.until.params["until"] == "crystals"
    assert crystals.until.params["phase"] == "cooling" and crystals.max_iterations == 10  # 20 min of 2 min looks


def test_crystallize_cools_a_heated_vessel_or_only_watches(lab):
    after_heat = bench_goals(
        lab, '<HeatChillToTemp vessel="dish" temp="60 °C"/>\n<Crystallize vessel="dish" temp="30 °C" time="5 min"/>'
    )
    assert kinds(after_heat) == ["heat", "heat", "heat", "wait", "loop"]
    assert after_heat[1].params == {"off": True} and after_heat[2].params["active"] is False
    assert after_heat[4].until.params["until"] == "crystals"
    cold = bench_goals(lab, '<Crystallize vessel="dish" stir="true" stir_speed="200 rpm"/>')
    assert kinds(cold) == ["loop"] and cold[0].body[0].action == "stir" and cold[0].until.params["procedure"] == "none"


def test_a_blueprint_call_is_planned_as_its_steps(lab):
    text = """<XDL><Blueprint id="Warm"><Hardware><Component id="v"/></Hardware>
    <Procedure><HeatChillToTemp vessel="v" temp="40 °C"/><Stir vessel="v" time="1 min"/></Procedure></Blueprint>
    <Synthesis><Hardware><Component id="dish" type="petri_dish"/></Hardware><Reagents/>
    <Procedure><Warm v="dish"/></Procedure></Synthesis></XDL>"""
    goals = goals_of(parse_string(text, source="bp.xdl"), lab)
    assert kinds(goals) == ["heat", "stir"] and goals[0].atoms == [Atom("heated", ("dish",))]
