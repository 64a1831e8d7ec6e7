"""Every file of the shared XDL corpus: the valid ones parse, the NEG_ ones are refused rightly.

SOURCES.txt lists the corpus (local file, repository, path, commit); files marked NEG_ are
intentionally invalid, and each must be refused with the error the reference gives.
"""

from pathlib import Path

import pytest

from chembt.errors import InputError
from chembt.xdl import parse_file

CORPUS = Path(__file__).resolve().parents[2] / "shared" / "xdl-corpus"
if not CORPUS.is_dir():
    CORPUS = Path("/work/shared/xdl-corpus")


def _listed() -> list[str]:
    sources = CORPUS / "SOURCES.txt"
    if not sources.is_file():
        return []
    return [line.split("\t")[0] for line in sources.read_text().splitlines() if line and not line.startswith("#")]


FILES = _listed()
pytestmark = pytest.mark.skipif(not FILES, reason="shared/xdl-corpus is not available on this machine")

# NEG_ file -> the reference's error (and the line it is at)
EXPECTED_REFUSALS = {
    "clairify_verifier_test03_NEG_invalid_action.xdl": (14, "Mix is not a valid step type."),
    "xdl2_NEG_missing_hardware_declaration.xdl": (
        17,
        '"reactor2" used as vessel in procedure but not declared in <Hardware> section of XDL',
    ),
    "xdl2_NEG_missing_reagent_declaration.xdl": (
        18,
        '"acetone" used as reagent in procedure but not declared in <Reagents> section of XDL',
    ),
}


def test_sources_list_the_whole_corpus():
    on_disk = sorted(p.name for p in CORPUS.glob("*.xdl"))
    assert sorted(FILES) == on_disk
    assert {name for name in FILES if "NEG_" in name} == set(EXPECTED_REFUSALS)


@pytest.mark.parametrize("name", [n for n in FILES if "NEG_" not in n])
def test_valid_corpus_file_parses(name):
    experiment = parse_file(CORPUS / name)
    steps = list(experiment.walk())
    assert steps, name
    for step in steps:
        assert step.line is not None and step.describe().startswith(step.name)


@pytest.mark.parametrize("name", sorted(EXPECTED_REFUSALS))
def test_negative_corpus_file_is_refused_with_the_reference_error(name):
    with pytest.raises(InputError) as info:
        parse_file(CORPUS / name)
    line, message = EXPECTED_REFUSALS[name]
    assert [(d.location.line, d.message) for d in info.value.diagnostics] == [(line, message)]


def test_corpus_specifics_are_read_right():
    """A few values that depend on the finer points of the grammar."""
    dmp = parse_file(CORPUS / "xdl2_DMP_with_parameters.xdl")
    dry = next(s for s in dmp.walk() if s.name == "Dry")
    assert dry.temp == 25.0  # param.temp="dry_temperature_1"
    anhydride = [s for s in dmp.walk() if s.name == "Add"][2]
    assert anhydride.volume == 200.0  # param.volume="acetic_anhydride_volume"
    blueprint = parse_file(CORPUS / "xdl2_parameter_resolution_blueprint.xdl")
    first, second, wait = blueprint.steps
    assert [s.time for s in first.children if s.name == "HeatChill"] == [8 * 3600.0]
    assert [s.volume for s in second.children if s.name == "Dissolve"] == [10.0, 13.0]
    assert wait.time == 180.0
    repeat = parse_file(CORPUS / "xdl2_repeat_until_done_basic.xdl").steps[2]
    assert repeat.monitor.name == "MockMeasure" and repeat.max_iterations == 5
    chloroquine = parse_file(CORPUS / "antiviral_chloroquine_v4.xdl")
    separate = next(s for s in chloroquine.walk() if s.name == "Separate")
    assert separate.repeats == 3 and separate.product_bottom is False
    assert chloroquine.version == "0.4.0"
