"""The XDL front end: structure, typed steps with normalised values, and collected errors."""

import textwrap

import pytest

from chembt.errors import InputError
from chembt.xdl import STEP_TYPES, Amount, parse_string
from chembt.xdl import steps as S


def xdl(procedure: str, hardware="reactor dish", reagents="water,salt", extra="") -> str:
    comps = "\n".join(f'    <Component id="{c}" type="reactor"/>' for c in hardware.split())
    reags = "\n".join(f'    <Reagent name="{r}"/>' for r in reagents.split(",") if r)
    return (
        "<Synthesis>\n  <Hardware>\n"
        + comps
        + "\n  </Hardware>\n  <Reagents>\n"
        + reags
        + "\n  </Reagents>\n"
        + extra
        + "  <Procedure>\n"
        + textwrap.indent(textwrap.dedent(procedure).strip(), "    ")
        + "\n  </Procedure>\n</Synthesis>\n"
    )


def errors(text: str) -> list[str]:
    with pytest.raises(InputError) as info:
        parse_string(text, source="t.xdl")
    return [str(d) for d in info.value.diagnostics]


@pytest.mark.parametrize(
    "attrs, field, value",
    [
        ('volume="10mL"', "volume", 10.0),
        ('volume="10 ml"', "volume", 10.0),
        ('volume="0.5 L"', "volume", 500.0),
        ('volume="250 uL"', "volume", 0.25),
        ('volume="12"', "volume", 12.0),
        ('mass="1.5 kg"', "mass", 1500.0),
        ('mass="20 mg"', "mass", 0.02),
        ('volume="1 mL" time="2h"', "time", 7200.0),
        ('volume="1 mL" time="3 hrs"', "time", 10800.0),
        ('volume="1 mL" time="5 m"', "time", 300.0),
        ('volume="1 mL" time="0.125 days"', "time", 10800.0),
        ('volume="1 mL" stir_speed="600 RPM"', "stir_speed", 600.0),
    ],
)
def test_add_values_are_normalised_to_standard_units(attrs, field, value):
    exp = parse_string(xdl(f'<Add vessel="reactor" reagent="water" {attrs}/>'))
    assert getattr(exp.steps[0], field) == pytest.approx(value)


@pytest.mark.parametrize(
    "text, value",
    [
        ("60°C", 60.0),
        ("60 °C", 60.0),
        ("70.0 °C", 70.0),
        ("333.15 K", 60.0),
        ("140 F", 60.0),
        ("-20°C", -20.0),
        ("150", 150.0),
    ],
)
def test_temperatures(text, value):
    exp = parse_string(xdl(f'<HeatChillToTemp vessel="reactor" temp="{text}"/>'))
    assert exp.steps[0].temp == pytest.approx(value)


def test_amount_forms_and_transfer_all():
    exp = parse_string(
        xdl(
            """
            <Add vessel="reactor" reagent="water" amount="10 mL"/>
            <Add vessel="reactor" reagent="salt" amount="5 g"/>
            <Add vessel="reactor" reagent="salt" amount="1.5 eq."/>
            <Add vessel="reactor" reagent="salt" amount="2 mmol"/>
            <Transfer from_vessel="reactor" to_vessel="dish" volume="all"/>
            <Evaporate rotavap_name="dish" pressure="1 bar"/>
            """
        )
    )
    water, salt, eq, mmol, transfer, evaporate = exp.steps
    assert (water.volume, water.amount) == (10.0, None)
    assert (salt.mass, salt.amount) == (5.0, None)
    assert eq.amount == Amount(1.5, "equivalents") and eq.volume is None
    assert mmol.amount == Amount(2.0, "amount")
    assert transfer.volume == "all"
    assert evaporate.vessel == "dish" and evaporate.pressure == 1000.0


def test_defaults_from_chemputerxdl():
    exp = parse_string(
        xdl('<Dissolve vessel="reactor" solvent="water" volume="10 mL"/><Stir vessel="dish" time="1 min"/>')
    )
    dissolve, stir = exp.steps
    assert (dissolve.time, dissolve.temp, dissolve.stir_speed) == (1200.0, 25.0, 400.0)
    assert stir.stir_speed == 250.0 and stir.time == 60.0


def test_every_standard_step_of_facts_md_has_a_class():
    standard = (
        "Add AddSolid Transfer Separate StartStir Stir StopStir HeatChill HeatChillToTemp StartHeatChill "
        "StopHeatChill HeatChillReturnToRT Wait Repeat Monitor Dissolve Crystallize Recrystallize Precipitate "
        "Filter FilterThrough WashSolid Dry Evaporate CleanVessel EvacuateAndRefill Purge StartPurge StopPurge "
        "Irradiate RunColumn ResetHandling AdjustPH Sonicate Distill Centrifugate Decant Sublimate Hydrogenate "
        "Microwave Confirm Async Await"
    ).split()
    assert set(standard) <= set(STEP_TYPES)
    for name in standard:
        assert "comment" in STEP_TYPES[name].attributes()


def test_both_roots_sections_metadata_and_version():
    body = """
      <Metadata product="x" description="demo"/>
      <Hardware><Component id="reactor" type="reactor"/></Hardware>
      <Reagents><Reagent id="water"/></Reagents>
      <Procedure>
        <Prep><Add vessel="reactor" reagent="water" volume="1 mL"/></Prep>
        <Reaction><Stir vessel="reactor" time="10 s"/></Reaction>
        <Workup><Wait time="1 s"/></Workup>
        <Purification><StopStir vessel="reactor"/></Purification>
      </Procedure>"""
    old = parse_string(f'<?xdl version="0.4.0" ?>\n<Synthesis>{body}</Synthesis>')
    new = parse_string(f"<XDL><Synthesis>{body}</Synthesis></XDL>")
    for exp in (old, new):
        assert [s.name for s in exp.steps] == ["Add", "Stir", "Wait", "StopStir"]
        assert [s.section for s in exp.steps] == ["Prep", "Reaction", "Workup", "Purification"]
        assert exp.metadata["product"] == "x" and "water" in exp.reagents
    assert old.version == "0.4.0"


def test_parameters_by_id_and_param_prefix():
    params = """  <Parameters>
    <Parameter id="t_react" type="time" value="2 h"/>
    <Parameter id="v_add" type="volume" value="5 mL"/>
  </Parameters>
"""
    exp = parse_string(
        xdl('<Wait time="t_react"/><Add vessel="reactor" reagent="water" param.volume="v_add"/>', extra=params)
    )
    assert exp.steps[0].time == 7200.0 and exp.steps[1].volume == 5.0
    assert exp.parameters["t_react"].value == 7200.0


def test_repeat_count_loop_variables_and_monitor():
    exp = parse_string(
        """<Synthesis><Hardware><Component id="dish"/></Hardware>
        <Reagents><Reagent name="THF" role="solvent"/><Reagent name="ether" role="solvent"/><Reagent name="salt"/></Reagents>
        <Procedure>
          <Repeat repeats="3"><Wait time="1 s"/></Repeat>
          <Repeat s.role="solvent"><Add vessel="dish" reagent="s" volume="1 mL"/></Repeat>
          <Repeat>
            <Add vessel="dish" reagent="salt" volume="4 mL"/>
            <Monitor vessel="dish" quantity="turbidity" threshold="2 %" max_repeats="20"/>
          </Repeat>
        </Procedure></Synthesis>"""
    )
    counted, looped, monitored = exp.steps
    assert counted.count == 3 and counted.max_iterations == 3 and counted.monitor is None
    assert looped.matches == {"s": ["THF", "ether"]} and looped.loop_variables == {"s": [("role", "solvent")]}
    assert monitored.count is None and isinstance(monitored.monitor, S.Monitor)
    assert monitored.monitor.threshold == pytest.approx(0.02) and monitored.max_iterations == 20
    assert [s.name for s in exp.walk()] == ["Repeat", "Wait", "Repeat", "Add", "Repeat", "Add", "Monitor"]


def test_async_await_and_blueprint_expansion():
    exp = parse_string(
        """<XDL>
        <Blueprint id="Warm">
          <Hardware><Component id="vessel_x"/></Hardware>
          <Parameters><Parameter id="t" type="temp" value="40 °C"/><Parameter id="d" type="time"/></Parameters>
          <Procedure><HeatChill vessel="vessel_x" param.temp="t" param.time="d"/></Procedure>
        </Blueprint>
        <Synthesis><Hardware><Component id="reactor"/></Hardware><Reagents/>
        <Procedure>
          <Async pid="a"><Wait time="5 s"/></Async>
          <Warm vessel_x="reactor" d="10 min"/>
          <Warm vessel_x="reactor" d="1 h" t="50 °C"/>
          <Await pid="a"/>
        </Procedure></Synthesis></XDL>"""
    )
    asynchronous, first, second, wait = exp.steps
    assert isinstance(asynchronous, S.Async) and asynchronous.children[0].time == 5.0
    assert first.name == "Warm" and first.children[0].vessel == "reactor"
    assert (first.children[0].temp, first.children[0].time) == (40.0, 600.0)
    assert (second.children[0].temp, second.children[0].time) == (50.0, 3600.0)
    assert isinstance(wait, S.Await) and "Warm" in exp.blueprints


def test_describe_is_one_normalised_line():
    exp = parse_string(xdl('<Add vessel="reactor" reagent="water" volume="0.01 L" stir="true" comment="first"/>'))
    step = exp.steps[0]
    assert step.describe() == "Add vessel=reactor reagent=water volume=10 mL stir=true"
    assert step.comment == "first" and step.line == 11 and step.col == 5


def test_reference_wording_with_line_and_column():
    text = xdl(
        """
        <Mix vessel="reactor"/>
        <Add vessel="reactor" reagent="water" volume="1 mL" colour="red"/>
        <Add vessel="reactor2" reagent="acetone" volume="1 mL"/>
        """
    )
    assert errors(text) == [
        "t.xdl:11:5: Mix is not a valid step type.",
        "t.xdl:12:57: colour is not a valid attribute for Add.",
        't.xdl:13:10: "reactor2" used as vessel in procedure but not declared in <Hardware> section of XDL',
        't.xdl:13:28: "acetone" used as reagent in procedure but not declared in <Reagents> section of XDL',
    ]


@pytest.mark.parametrize(
    "step, expected",
    [
        (
            '<Add vessel="reactor" reagent="water" volume="-5 mL"/>',
            'Add: Value "-5 mL" does not match "volume" prop limit. Expected a volume such as "10 mL" (it cannot be negative).',
        ),
        ('<Add vessel="reactor" reagent="water" volume="5 g"/>', 'does not match "volume" prop limit'),
        ('<HeatChillToTemp vessel="reactor" temp="-300 °C"/>', "below absolute zero"),
        ('<Stir vessel="reactor" time="soon"/>', 'Expected a time such as "20 min"'),
        ('<Stir vessel="reactor"/>', 'Stir: missing mandatory attribute "time"'),
        ('<Add vessel="reactor" reagent="water" stir="maybe" volume="1"/>', 'Expected "true" or "false"'),
        ('<Add vessel="reactor" reagent="water"/>', "Add: say how much to add"),
        (
            '<Repeat repeats="2"><Wait time="1"/><Monitor quantity="pH"/></Repeat>',
            "cannot have both repeats and a measurement",
        ),
        ("<Repeat></Repeat>", "Repeat: No children specified."),
        ('<Repeat><Wait time="1"/></Repeat>', "would never end"),
        ('<Await pid="x"/>', 'no <Async pid="x">'),
        ('<Wait time="1"><Wait time="2"/></Wait>', "cannot contain other elements"),
        ('<Monitor vessel="reactor" quantity="turbidity" threshold="150 %"/>', 'does not match "threshold" prop limit'),
        ('<Wait param.time="nope"/>', '"nope" used as parameter in procedure but not declared'),
        (
            '<Stir vessel="reactor" time="1" purpose="fun"/>',
            'Stir: Value "fun" does not match "purpose" prop limit. Expecting one of "dissolve".',
        ),
        (
            '<Separate purpose="mix" from_vessel="reactor" separation_vessel="dish" to_vessel="dish"/>',
            'Expecting one of "extract" or "wash".',
        ),
    ],
)
def test_bad_values_and_structure(step, expected):
    found = errors(xdl(step))
    assert any(expected in message for message in found), found


def test_declaration_errors_are_all_collected():
    text = """<Synthesis>
  <Hardware>
    <Component id="r"/>
    <Component id="r"/>
    <Component type="x"/>
  </Hardware>
  <Reagents><Reagent name="w"/><Reagent name="w"/><Reagent name="v" density="heavy" role="chef"/></Reagents>
  <Banana/>
  <Procedure><Add vessel="r" reagent="w" volume="1 mL"/><Stir vessel="q" time="-1 s"/></Procedure>
</Synthesis>"""
    found = errors(text)
    assert len(found) == 8, found
    assert any('"role" prop limit. Expecting one of "solvent", "reagent"' in m for m in found)
    assert found[0].startswith('t.xdl:4:16: duplicate id "r" in <Hardware> (first declared at line 3)')
    assert any("Banana" in m and "not a section of <Synthesis>" in m for m in found)
    assert any('duplicate reagent "w"' in m for m in found)
    assert any('"density" prop limit' in m for m in found)
    assert any('"q" used as vessel' in m for m in found) and any('"-1 s"' in m for m in found)


def test_root_and_synthesis_structure_errors():
    assert "starts with <Synthesis> or <XDL>" in errors("<Recipe/>")[0]
    assert "has no <Procedure>" in errors("<Synthesis><Hardware/></Synthesis>")[0]
    assert "holds no <Synthesis>" in errors("<XDL/>")[0]
    assert "steps go inside <Procedure>" in errors("<Synthesis><Add/><Procedure/></Synthesis>")[0]


def test_blueprint_errors():
    text = """<XDL>
<Blueprint id="Warm">
  <Hardware><Component id="v"/></Hardware>
  <Parameters><Parameter id="d" type="time"/></Parameters>
  <Procedure><HeatChill vessel="v" temp="40" param.time="d"/></Procedure>
</Blueprint>
<Synthesis><Hardware><Component id="reactor"/></Hardware><Reagents/>
<Procedure>
  <Warm v="reactor"/>
  <Warm v="pot" d="1 h" speed="2"/>
</Procedure></Synthesis></XDL>"""
    found = errors(text)
    assert any(m.startswith("t.xdl:5:") and 'parameter "d" has no value' in m for m in found), found
    assert any(m.startswith("t.xdl:10:") and '"pot" used as vessel' in m for m in found), found
    assert any(m.startswith("t.xdl:10:") and "speed is not a valid attribute for Warm." in m for m in found), found
