"""The step library as one table: every reference step and property parses, typed as the reference types it."""

from pathlib import Path

import pytest

from chembt.errors import InputError
from chembt.xdl import STEP_TYPES, parse_string
from chembt.xdl import steps as S
from chembt.xdl.library import TABLE_PATH, from_markdown, load, property_kind

REFERENCE_MD = Path(__file__).resolve().parents[2] / "shared" / "reference" / "xdl-steps.md"
if not REFERENCE_MD.is_file():
    REFERENCE_MD = Path("/work/shared/reference/xdl-steps.md")

STRUCTURE = {"Reagent", "Metadata"}  # declarations, not steps


def xdl(procedure: str, hardware=("reactor", "filter", "rotavap", "flask"), reagents=("water", "ether", "DCM")) -> str:
    parts = "".join(f'<Component id="{h}" type="{h}"/>' for h in hardware)
    names = "".join(f'<Reagent name="{r}"/>' for r in reagents)
    return f"<Synthesis>\n<Hardware>{parts}</Hardware>\n<Reagents>{names}</Reagents>\n<Procedure>\n{procedure}\n</Procedure>\n</Synthesis>"


def errors(text: str) -> list[str]:
    with pytest.raises(InputError) as info:
        parse_string(text, source="t.xdl")
    return [str(d) for d in info.value.diagnostics]


@pytest.mark.skipif(not REFERENCE_MD.is_file(), reason="shared/reference/xdl-steps.md is not on this machine")
def test_the_table_holds_every_step_and_property_of_the_reference_list():
    reference = from_markdown(REFERENCE_MD.read_text(encoding="utf-8"))
    assert len(reference) >= 130
    _, _, declarations = load()
    for name, entry in reference.items():
        if name in STRUCTURE:
            assert name in declarations
            continue
        assert name in STEP_TYPES, name
        spellings = STEP_TYPES[name].spellings()
        for prop, info in entry["properties"].items():
            if property_kind(prop, info["type"], info.get("default")) is None:
                continue  # children and callbacks: structure, not attributes
            assert prop in spellings, f"{name}.{prop}"


def test_the_table_is_shipped_data_not_classes():
    source = Path(S.__file__).read_text(encoding="utf-8")
    assert source.count("@dataclass") <= 8  # the control-flow steps only; the rest are generated
    assert TABLE_PATH.is_file() and len(STEP_TYPES) >= 135


@pytest.mark.parametrize(
    "name, reference_type, default, kind",
    [
        ("volume", "float", "'20 mL'", "volume"), ("time", "float", "None", "time"), ("stir_speed", "float", "None", "speed"),
        ("vacuum_pressure", "float", "'50 mbar'", "pressure"), ("addition_speed", "float", "'4 hrs'", "time"),
        ("aspiration_speed", "float", "10", "number"), ("crystallize_temp", "float", "'25°C'", "temperature"),
        ("vessel", "VESSEL_PROP_TYPE", None, "vessel"), ("solvent", "REAGENT_PROP_TYPE", None, "reagent"),
        ("stir", "Union[bool, str]", "True", "stir_mode"), ("repeat", "int", "1", "int"), ("amount", "str", "None", "amount"),
        ("children", "Union[Step, List[Step]]", None, None), ("on_reading", "Callable", None, None),
    ],
)  # fmt: skip
def test_property_kinds_follow_the_reference_types_and_units(name, reference_type, default, kind):
    assert property_kind(name, reference_type, default) == kind


def test_the_refused_chemputerxdl_forms_parse():
    """The issue's list: WashSolid repeat, Dry vacuum_pressure, Wait queue, Evacuate, CMove, empty attributes."""
    exp = parse_string(
        xdl("""
      <WashSolid vessel="filter" solvent="ether" volume="15 mL" repeat="3" stir="solvent"/>
      <Dry vessel="filter" vacuum_pressure="50mbar" time="2 h"/>
      <Wait time="5 min" queue="reactor_queue"/>
      <Evacuate vessel="reactor" evacuations="5"/>
      <CMove from_vessel="flask" to_vessel="reactor" volume="5 mL"/>
      <Separate purpose="extract" from_vessel="reactor" separation_vessel="flask" to_vessel="rotavap" product_bottom="False" solvent=""/>
    """)
    )
    wash, dry, wait, evacuate, cmove, separate = exp.steps
    assert (wash.repeat, wash.stir, wash.volume) == (3, "solvent", 15.0)
    assert dry.vacuum_pressure == 50.0 and dry.time == 7200.0
    assert wait.queue == "reactor_queue" and wait.time == 300.0
    assert evacuate.evacuations == 5 and evacuate.vacuum_pressure == 50.0  # the default, in mbar
    assert (cmove.from_vessel, cmove.volume, cmove.use_backbone) == ("flask", 5.0, True)
    assert separate.solvent is None and separate.product_bottom is False  # solvent="" is unset


def test_an_empty_mandatory_attribute_is_missing():
    found = errors(xdl('<Stir vessel="reactor" time=""/>'))
    assert found == ['t.xdl:5:1: Stir: missing mandatory attribute "time" (a time such as "20 min")']


def test_a_step_that_several_implementations_define_takes_either_mandatory_set():
    chemputer, xdl2 = parse_string(xdl('<Filter filter_vessel="filter"/>\n<Filter vessel="filter"/>')).steps
    assert chemputer.vessel == xdl2.vessel == "filter"
    assert errors(xdl("<Filter/>")) == [
        't.xdl:5:1: Filter: missing mandatory attribute "vessel" (a vessel id declared in <Hardware>)'
    ]


@pytest.mark.parametrize(
    "step, message",
    [
        ('<Stir vessel="reactor" time="5 min" stirspeed="300 rpm"/>',
         "stirspeed is not a valid attribute for Stir. (stirspeed: did you mean stir_speed?)"),
        ('<HeatChill vessel="reactor" temp="50 °C" time="1 h" tmp="3"/>', "tmp is not a valid attribute for HeatChill."),
        ('<Stirr vessel="reactor" time="5 min"/>', "Stirr is not a valid step type. (Stirr: did you mean Stir?)"),
        ('<HeatchillToTemp vessel="reactor" temp="50 °C"/>',
         "HeatchillToTemp is not a valid step type. (HeatchillToTemp: did you mean HeatChillToTemp?)"),
        ('<WashSolid vessel="filter" solvent="ether" repats="2"/>', "(repats: did you mean repeats?)"),
    ],
)  # fmt: skip
def test_unknown_names_are_errors_at_their_line_with_the_near_miss(step, message):
    found = errors(xdl(step))
    assert len(found) == 1 and found[0].startswith("t.xdl:5:") and message in found[0]


@pytest.mark.parametrize(
    "step, message",
    [
        ('<Dry vessel="filter" vacuum_pressure="50 mL"/>', 'Dry: Value "50 mL" does not match "vacuum_pressure" prop limit.'),
        ('<Evacuate vessel="reactor" evacuations="three"/>', 'Evacuate: Value "three" does not match "evacuations" prop limit.'),
        ('<CMove from_vessel="a" to_vessel="b" volume="5 mL" use_backbone="maybe"/>',
         'CMove: Value "maybe" does not match "use_backbone" prop limit. Expected "true" or "false".'),
        ('<Evacuate vessel="reactor2"/>', '"reactor2" used as vessel in procedure but not declared in <Hardware> section of XDL'),
        ('<Dissolve vessel="reactor" solvent="acetone" volume="5 mL"/>',
         '"acetone" used as reagent in procedure but not declared in <Reagents> section of XDL'),
        ('<WashSolid vessel="filter" solvent="ether" stir_time="-5 s"/>', "it cannot be negative"),
    ],
)  # fmt: skip
def test_values_are_checked_as_the_reference_checks_them(step, message):
    found = errors(xdl(step))
    assert len(found) == 1 and message in found[0], found


def test_platform_properties_on_the_root_and_components_are_kept():
    text = """<Synthesis auto_clean="false" filter_dead_volume_method="solvent">
      <Hardware><Component id="reactor" type="reactor" max_volume="100" label="R1" current_volume=""/></Hardware>
      <Reagents><Reagent name="water" clean_with="" molecular_formula="H2O"/></Reagents>
      <Procedure><Wait time="1 s"/></Procedure></Synthesis>"""
    exp = parse_string(text)
    assert exp.metadata["synthesis.auto_clean"] == "false"
    assert exp.hardware["reactor"].properties == {"max_volume": "100", "label": "R1"}
    assert "clean_with" not in exp.reagents["water"].properties


def test_loop_repeat_monitor_async_await_blueprint_and_parameters():
    text = """<?xdl version="2.0.0" ?>
<XDL>
  <Blueprint id="Warm">
    <Hardware><Component id="r"/></Hardware>
    <Parameters><Parameter id="t" type="temp" value="40 °C"/></Parameters>
    <Procedure><HeatChillToTemp vessel="r" temp="t"/></Procedure>
  </Blueprint>
  <Synthesis>
    <Hardware><Component id="reactor" type="reactor"/></Hardware>
    <Reagents><Reagent name="water" role="solvent"/></Reagents>
    <Parameters><Parameter id="stir_time" type="time" value="10 min"/></Parameters>
    <Procedure>
      <Warm r="reactor" t="50 °C"/>
      <Async pid="heat"><HeatChill vessel="reactor" temp="30 °C" time="1 h"/></Async>
      <Stir vessel="reactor" time="stir_time"/>
      <Await pid="heat"/>
      <Loop><Stir vessel="reactor" time="1 min"/><Monitor target="reactor" quantity="temperature" min="20"/></Loop>
      <Repeat repeats="2"><Add vessel="reactor" reagent="water" volume="1 mL"/></Repeat>
    </Procedure>
  </Synthesis>
</XDL>"""
    exp = parse_string(text)
    warm, block, stir, wait, loop, repeat = exp.steps
    assert warm.body[0].temp == 50.0 and warm.body[0].vessel == "reactor"
    assert block.pid == "heat" and block.body[0].time == 3600.0 and wait.pid == "heat"
    assert stir.time == 600.0
    assert isinstance(loop, S.Loop) and loop.monitor.vessel == "reactor" and loop.count is None
    assert repeat.count == 2 and repeat.describe() == "Repeat 2 times: 1 steps"
    assert exp.version == "2.0.0" and [s.name for s in exp.walk()].count("Stir") == 2


def test_a_loop_has_no_count_and_a_container_step_needs_children():
    assert "repeats is not a valid attribute for Loop." in errors(xdl('<Loop repeats="2"><Wait time="1 s"/></Loop>'))[0]
    assert errors(xdl('<Async pid="a"></Async>')) == ["t.xdl:5:1: Async: No children specified."]
