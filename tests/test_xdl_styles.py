"""XDL written by others' tools: SynthReader outputs and ChemputerXDL integration files are read as the reference reads them.

tests/data/xdl_styles holds files in both styles (see its README); the issue's figures are
at least 95 % of SynthReader outputs and 90 % of ChemputerXDL files accepted, never a
traceback. Here every one of them must be accepted, and the values that depend on the
styles' idioms must come out right.
"""

from pathlib import Path

import pytest

from chembt.errors import InputError
from chembt.xdl import parse_file

STYLES = Path(__file__).parent / "data" / "xdl_styles"
FILES = sorted(STYLES.glob("*.xdl"))


def test_both_styles_are_there():
    kinds = {path.name.split("_")[0] for path in FILES}
    assert kinds == {"synthreader", "chemputerxdl"} and len(FILES) >= 12


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_accepted(path):
    try:
        experiment = parse_file(path)
    except InputError as exc:  # the diagnostics are the failure message, not a traceback of ours
        pytest.fail(f"{path.name} refused:\n{exc}")
    assert all(step.line and step.describe().startswith(step.name) for step in experiment.walk())


def steps(name: str, tag: str):
    return [s for s in parse_file(STYLES / name).walk() if s.name == tag]


def test_synthreader_idioms():
    add = steps("synthreader_cyclopropanation.xdl", "Add")[2]
    assert (add.volume, add.time, add.stir, add.stir_speed) == (13.4, 1200.0, True, 600.0)
    assert [s.temp for s in steps("synthreader_cyclopropanation.xdl", "HeatChillToTemp")] == [0.0]
    assert steps("synthreader_cyclopropanation.xdl", "Transfer")[0].volume == "all"
    assert steps("synthreader_cyclopropanation.xdl", "Repeat")[0].count == 2
    distill = steps("synthreader_cyclopropanation.xdl", "Distill")[0]
    assert distill.vessel is None and distill.pressure == pytest.approx(1013.25)  # bare, with the reference's 1 atm
    first, second = steps("synthreader_amine_salt.xdl", "Separate")
    assert first.solvent is None and first.repeats == 1 and first.product_bottom is False  # solvent="", n_separations
    assert (second.solvent, second.through, second.solvent_volume) == ("brine", "sodium sulfate", 35.0)
    assert steps("synthreader_amine_salt.xdl", "Evaporate")[0].vessel == "rotavap"  # rotavap_name
    assert steps("synthreader_amine_salt.xdl", "WashSolid")[0].repeat == 2
    cooled = steps("synthreader_oxazole.xdl", "HeatChillToTemp")[0]
    assert cooled.active is False and cooled.temp == 25.0
    recrystallize = steps("synthreader_recrystallisation.xdl", "Recrystallize")[0]
    assert (recrystallize.dissolve_temp, recrystallize.crystallize_temp, recrystallize.time) == (95.0, 4.0, 3600.0)
    stir = steps("synthreader_sections.xdl", "Stir")[0]
    assert stir.stir_speed == 250.0 and "stir_speed" not in stir.given  # stir_speed="" leaves the default


def test_chemputerxdl_idioms():
    name = "chemputerxdl_fluorination_workup.xdl"
    experiment = parse_file(STYLES / name)
    assert experiment.metadata["synthesis.filter_dead_volume_method"] == "solvent"
    assert steps(name, "Add")[4].volume == 5400.0  # "5.4L"
    assert [s.temp for s in steps(name, "HeatChillToTemp")] == [45.0, -40.0]  # bare numbers are °C
    wash = steps(name, "WashSolid")[0]
    assert (wash.repeat, wash.stir, wash.stir_time, wash.vacuum_time, wash.stir_speed) == (
        3,
        "solvent",
        300.0,
        60.0,
        800.0,
    )
    assert [s.vacuum_pressure for s in steps(name, "Dry")] == [None, 50.0, 100.0]
    assert (
        steps(name, "FilterThrough")[0].through_cartridge == "cartridge_celite_A"
    )  # an internal property the file carries
    assert steps(name, "Evaporate")[0].pressure == 750.0
    assert steps("chemputerxdl_dry_in_filter.xdl", "Dry")[0].vessel == "filter"  # filter_vessel, an older spelling
    assert steps("chemputerxdl_dry_in_filter.xdl", "WashSolid")[0].volume == 20.0  # ChemputerXDL's default
    waits = steps("chemputerxdl_backbone_moves.xdl", "Wait")
    assert waits[0].queue == "backbone" and waits[1].wait_recording_speed == 2000.0
    cmove = steps("chemputerxdl_backbone_moves.xdl", "CMove")
    assert [(m.volume, m.repeats) for m in cmove] == [(10.0, 1), (5.0, 2)]
    evacuate = steps("chemputerxdl_evacuate.xdl", "Evacuate")
    assert [(e.evacuations, e.vacuum_pressure, e.after_inert_gas_wait_time) for e in evacuate] == [
        (3, 50.0, 60.0),
        (5, 20.0, 30.0),
    ]
    reactor = parse_file(STYLES / "chemputerxdl_backbone_moves.xdl").hardware["reactor"]
    assert reactor.type == "ChemputerReactor" and reactor.properties["max_volume"] == "100"


def test_a_typo_in_such_a_file_is_still_an_error_at_its_line(tmp_path):
    text = (STYLES / "chemputerxdl_evacuate.xdl").read_text().replace('evacuations="5"', 'evacuation="5"')
    broken = tmp_path / "typo.xdl"
    broken.write_text(text)
    with pytest.raises(InputError) as info:
        parse_file(broken)
    [diagnostic] = info.value.diagnostics
    assert diagnostic.location.line == 24
    assert (
        diagnostic.message
        == "evacuation is not a valid attribute for Evacuate. (evacuation: did you mean evacuations?)"
    )
