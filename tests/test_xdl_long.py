"""A 1,000-step file is read whole and right: every step, at its line, with every error found (its speed: tools/bench_xdl.py)."""

import pytest

from chembt.errors import InputError
from chembt.resources import tree_file
from chembt.world.capability import executability
from chembt.world.layout import load_lab
from chembt.xdl import parse_string
from chembt.xdl.synthetic import long_experiment, step_line

STEPS = 1000


@pytest.fixture(scope="module")
def text():
    return long_experiment(STEPS)


def test_every_step_is_read_at_its_line(text):
    experiment = parse_string(text, source="long.xdl")
    assert len(experiment.steps) == STEPS and sum(1 for _ in experiment.walk()) == STEPS + 2 * (STEPS // 10)
    for index in (0, 1, 6, 499, 777, STEPS - 1):
        assert experiment.steps[index].line == step_line(text, index)
    stirs = [s for s in experiment.steps if s.name == "Stir"]
    assert len(stirs) == STEPS // 10 and all(s.time == 30.0 for s in stirs)  # the parameter, resolved everywhere
    repeats = [s for s in experiment.steps if s.name == "Repeat"]
    assert all(r.max_iterations == 5 and r.monitor.threshold == 0.02 for r in repeats)


def test_errors_far_down_a_long_file_are_all_found_at_their_lines(text):
    lines = text.splitlines()
    for index, wrong in ((321, "stirspeed"), (651, "stir_sped"), (981, "stirspeed")):
        at = step_line(text, index) - 1
        assert lines[at].strip().startswith("<Stir ")
        lines[at] = lines[at].replace("stir_speed=", f"{wrong}=")
    with pytest.raises(InputError) as info:
        parse_string("\n".join(lines), source="long.xdl")
    found = [(d.location.line, d.message) for d in info.value.diagnostics]
    assert [line for line, _ in found] == [step_line(text, i) for i in (321, 651, 981)]
    assert all(message.endswith("did you mean stir_speed?)") for _, message in found)


def test_what_the_bench_can_execute_of_a_long_file(text):
    verdicts = executability(parse_string(text, source="long.xdl"), load_lab(tree_file("labs/paper_lab.yaml")))
    refused = {v.step.name for v in verdicts if not v.executable}
    assert refused == {"WashSolid"} and sum(not v.executable for v in verdicts) == STEPS // 10
