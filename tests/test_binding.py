"""Binding experiments to a lab: the paper's experiments fit paper_lab; misfits are refused at the XDL's line."""

import dataclasses

import pytest

from chembt.errors import InputError
from chembt.resources import tree_file
from chembt.world.binding import bind
from chembt.world.layout import load_lab
from chembt.xdl import parse_file, parse_string

EXPERIMENTS = ["solubility_nacl", "solubility_sucrose", "solubility_alum", "recrystallization_alum"]


@pytest.fixture(scope="module")
def lab():
    return load_lab(tree_file("labs/paper_lab.yaml"))


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_paper_experiments_bind_to_paper_lab(lab, name):
    experiment = parse_file(tree_file(f"{name}.xdl"))
    binding = bind(experiment, lab)
    assert binding.vessels == {"dish": "dish"}
    assert binding.reagents["water"] == "water_beaker"
    assert len(binding.steps) == len(list(experiment.walk()))
    stir = next(b for b in binding.steps if b.step.name == "Stir")
    assert stir.device == "hotplate"


def test_solubility_shape_and_quantities():
    """Each solubility file: solute weighed into the dish, then water in a Monitor-ended Repeat."""
    expected = {
        "solubility_nacl": ("sodium chloride", 12.0, 35.94),
        "solubility_sucrose": ("sucrose", 40.0, 203.9),
        "solubility_alum": ("potassium alum", 4.0, 11.63),
    }
    for name, (solute, mass, solubility) in expected.items():
        add_solid, repeat = parse_file(tree_file(f"{name}.xdl")).steps
        assert (add_solid.name, add_solid.reagent, add_solid.mass, add_solid.vessel) == (
            "AddSolid",
            solute,
            mass,
            "dish",
        )
        add, stir, monitor = repeat.children
        assert (add.name, add.reagent, add.vessel) == ("Add", "water", "dish") and add.volume > 0
        assert monitor is repeat.monitor and monitor.quantity == "turbidity" and repeat.count is None
        water_needed = mass / solubility * 100.0
        assert water_needed + mass / 1.5 < 60.0  # solution fits the dish
        assert add.volume < water_needed  # the first increment does not overshoot


def test_recrystallisation_heats_dissolves_hot_then_cools(lab):
    steps = list(parse_file(tree_file("recrystallization_alum.xdl")).walk())
    names = [s.name for s in steps]
    assert names.index("HeatChillToTemp") < names.index("AddSolid") < names.index("StopHeatChill")
    heat, cool = [s for s in steps if s.name == "HeatChillToTemp"]
    assert heat.temp == 60.0 and heat.active and cool.temp == 30.0 and not cool.active
    assert sum(s.name == "Monitor" for s in steps) == 2


def _bind_text(
    lab,
    procedure,
    hardware='<Component id="dish"/>',
    reagents='<Reagent name="water"/><Reagent name="potassium alum"/>',
):
    text = f"<Synthesis>\n<Hardware>{hardware}</Hardware>\n<Reagents>{reagents}</Reagents>\n<Procedure>\n{procedure}\n</Procedure>\n</Synthesis>\n"
    return bind(parse_string(text, source="exp.xdl"), lab)


def _refusals(lab, procedure, **kw) -> list[str]:
    with pytest.raises(InputError) as info:
        _bind_text(lab, procedure, **kw)
    return [str(d) for d in info.value.diagnostics]


def test_missing_vessel_names_the_component_line(lab):
    (message,) = _refusals(lab, '<Stir vessel="reactor" time="1 min"/>', hardware='<Component id="reactor"/>')
    assert message.startswith('exp.xdl:2: vessel "reactor" is not in lab paper_lab') and "dish" in message


def test_hardware_map_maps_xdl_ids_onto_lab_objects(lab):
    mapped = dataclasses.replace(lab, hardware_map={"reactor": "dish"})
    binding = _bind_text(mapped, '<Stir vessel="reactor" time="1 min"/>', hardware='<Component id="reactor"/>')
    assert binding.vessels == {"reactor": "dish"}
    assert "reactor -> dish (petri_dish on hotplate)" in binding.steps[0].describe(mapped)


def test_reagent_no_container_holds(lab):
    (message,) = _refusals(
        lab, '<AddSolid vessel="dish" reagent="gold" mass="1 g"/>', reagents='<Reagent name="gold"/>'
    )
    assert message.startswith('exp.xdl:5:1: AddSolid: no container in lab paper_lab holds reagent "gold"')


def test_volume_beyond_capacity_and_stock(lab):
    found = _refusals(
        lab, '<Add vessel="dish" reagent="water" volume="50 mL"/>\n<Add vessel="dish" reagent="water" volume="30 mL"/>'
    )
    assert found == ["exp.xdl:6:1: Add: 30 mL more would fill dish to 80 mL; it holds at most 70 mL"]
    found = _refusals(lab, '<Repeat repeats="4"><Add vessel="dish" reagent="water" volume="40 mL"/></Repeat>')
    assert any("water_beaker holds 30 mL of water; 40 mL more is needed" in m for m in found)
    (message,) = _refusals(lab, '<AddSolid vessel="dish" reagent="potassium alum" mass="50 g"/>')
    assert "alum_beaker holds 40 g of potassium alum; 50 g more is needed" in message


def test_temperatures_the_hotplate_or_vessel_cannot_take(lab):
    (message,) = _refusals(lab, '<HeatChillToTemp vessel="dish" temp="150 °C"/>')
    assert message == "exp.xdl:5:1: HeatChillToTemp: temp 150 °C is above what dish takes (120 °C)"
    hot_dish = dataclasses.replace(
        lab, vessels={**lab.vessels, "dish": dataclasses.replace(lab.vessels["dish"], max_temperature_c=500.0)}
    )
    (message,) = _refusals(hot_dish, '<HeatChill vessel="dish" temp="400 °C" time="1 min"/>')
    assert "above what hotplate reaches (340 °C)" in message
    (message,) = _refusals(lab, '<HeatChillToTemp vessel="dish" temp="5 °C"/>')
    assert "below room temperature; hotplate heats only" in message
    _bind_text(lab, '<HeatChillToTemp vessel="dish" temp="25 °C" active="false"/>')


def test_heating_or_stirring_off_the_hotplate(lab):
    found = _refusals(
        lab,
        '<HeatChillToTemp vessel="water_beaker" temp="50 °C"/>\n<Stir vessel="water_beaker" time="1 min"/>',
        hardware='<Component id="water_beaker"/>',
    )
    assert found[0].startswith("exp.xdl:5:1: HeatChillToTemp: water_beaker stands on balance, not on a hotplate")
    assert found[1] == "exp.xdl:6:1: Stir: water_beaker stands on balance, not on a stirrer"
    no_bar = dataclasses.replace(
        lab, vessels={**lab.vessels, "dish": dataclasses.replace(lab.vessels["dish"], stir_bar=False)}
    )
    (message,) = _refusals(no_bar, '<Stir vessel="dish" time="1 min"/>')
    assert "dish has no stir bar" in message


def test_all_problems_are_reported_together(lab):
    found = _refusals(
        lab,
        '<AddSolid vessel="dish" reagent="gold" mass="1 g"/>\n<HeatChillToTemp vessel="dish" temp="150 °C"/>\n<Add vessel="dish" reagent="water" volume="90 mL"/>',
        reagents='<Reagent name="gold"/><Reagent name="water"/>',
    )
    assert [m.split(":")[1] for m in found] == ["5", "6", "7"]
