"""The campaign YAML: the grid, parameters, faults, and every bad input at its file:line (exit 2)."""

import pytest

from chembt.campaign.runs import substitute_parameters
from chembt.campaign.spec import load_campaign
from chembt.cli import main
from chembt.errors import InputError
from chembt.resources import tree_file
from chembt.xdl import parse_string

XDL = tree_file("solubility_curve_alum.xdl")


def write(tmp_path, text, name="c.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_the_grid_is_the_product_of_the_lists(tmp_path):
    spec = load_campaign(
        write(
            tmp_path,
            """
name: salts
runs:
  experiments: [trees/solubility_nacl.xdl, trees/solubility_sucrose.xdl]
  labs: [trees/labs/paper_lab.yaml]
  robots: [panda8, panda7]
  seeds: [0, 1, 2]
timeout: 30 min
""",
        )
    )
    assert spec.name == "salts" and spec.timeout_s == 1800.0
    assert len(spec.runs) == 2 * 2 * 3
    assert len({r.run_id for r in spec.runs}) == 12  # every run has its own folder
    assert {(r.experiment, r.robot, r.seed) for r in spec.runs} == {
        (e, r, s)
        for e in ("trees/solubility_nacl.xdl", "trees/solubility_sucrose.xdl")
        for r in ("panda8", "panda7")
        for s in (0, 1, 2)
    }
    # the same YAML gives the same ids (resume depends on it)
    assert [r.run_id for r in load_campaign(tmp_path / "c.yaml").runs] == [r.run_id for r in spec.runs]


def test_parameters_product_and_explicit_combinations(tmp_path):
    spec = load_campaign(
        write(
            tmp_path,
            f"""
name: curve
runs:
  experiments:
    - {XDL}
    - path: {XDL}
      parameters:
        - {{temperature: 25 °C, solute_mass: 4 g}}
        - {{temperature: 55 °C, solute_mass: 17 g}}
  parameters: {{temperature: [20 °C, 50 °C], water: [20 mL, 24 mL]}}
""",
        )
    )
    first = [r.parameters for r in spec.runs if r.parameters.get("water")]
    assert len(first) == 4 and {p["temperature"] for p in first} == {"20 °C", "50 °C"}
    own = [r.parameters for r in spec.runs if "solute_mass" in r.parameters]
    assert own == [{"temperature": "25 °C", "solute_mass": "4 g"}, {"temperature": "55 °C", "solute_mass": "17 g"}]
    assert spec.runs[0].robot == "panda8" and spec.runs[0].seed == 0  # the defaults


def test_faults_make_a_dimension_with_a_time_drawn_per_run(tmp_path):
    text = """
name: f
runs:
  experiments: [trees/campaigns/heat_stir_check.xdl]
  seeds: [0, 1, 2]
faults:
  kinds: [disconnect, stuck_stirrer]
  devices: [hotplate, balance]
  window: [25 s, 140 s]
"""
    spec = load_campaign(write(tmp_path, text))
    kinds = [(r.fault.kind, r.fault.device) for r in spec.runs]
    assert ("stuck_stirrer", "balance") not in kinds  # a balance has no stirrer
    assert len(spec.runs) == 3 * 3
    assert all(25.0 <= r.fault.at_s <= 140.0 for r in spec.runs)
    assert len({r.fault.at_s for r in spec.runs}) > 1
    assert [r.fault.at_s for r in load_campaign(write(tmp_path, text, "d.yaml")).runs] == [
        r.fault.at_s for r in spec.runs
    ]


@pytest.mark.parametrize(
    "body, line, message",
    [
        ("name: x\nruns:\n  experiments: [trees/nope.xdl]\n", 3, "no such experiment: trees/nope.xdl"),
        (
            "name: x\nruns:\n  experiments: [trees/solubility_nacl.xdl]\n  robots: [panda9]\n",
            4,
            "unknown robot 'panda9'",
        ),
        (
            "name: x\nruns:\n  experiments: [trees/solubility_nacl.xdl]\n  seeds: [0, -1]\n",
            4,
            "a seed is a whole number",
        ),
        ("name: x\nruns:\n  experiments: [trees/solubility_nacl.xdl]\ntimeout: 30 parsecs\n", 4, "expected a time"),
        ("name: x\nruns:\n  experiments: [trees/solubility_nacl.xdl]\n  colour: red\n", 4, "unknown key 'colour'"),
        (
            "name: x\nruns:\n  experiments: [trees/solubility_nacl.xdl]\n  parameters: {temp: [20 °C]}\n",
            3,
            "parameter 'temp' is not declared in trees/solubility_nacl.xdl's <Parameters>",
        ),
        (
            "name: x\nruns:\n  experiments: [trees/hotplate_check.xml]\n  parameters: {temp: [20 °C]}\n",
            3,
            "parameters are for XDL experiments",
        ),
        (
            "name: x\nruns:\n  experiments: [trees/solubility_nacl.xdl]\nfaults:\n  kinds: [meteor]\n",
            5,
            "unknown fault 'meteor'",
        ),
        (
            "name: x\nruns:\n  experiments: [trees/solubility_nacl.xdl]\nfaults:\n  devices: [chiller]\n",
            5,
            "has no device 'chiller'",
        ),
        ("name: x\nruns: [1, 2\n", 3, "malformed YAML"),
        ("name: a b\nruns:\n  experiments: [trees/solubility_nacl.xdl]\n", 1, "name: a word"),
    ],
)
def test_bad_input_is_named_at_its_line(tmp_path, body, line, message):
    path = write(tmp_path, body)
    with pytest.raises(InputError) as info:
        load_campaign(path)
    text = str(info.value)
    assert message in text
    assert f"{path}:{line}" in text


def test_every_problem_at_once_and_exit_2_without_a_traceback(tmp_path, capsys):
    path = write(tmp_path, "name: x\nruns:\n  experiments: [trees/nope.xdl]\n  robots: [panda9]\n")
    assert main(["campaign", str(path)]) == 2
    err = capsys.readouterr().err
    assert "no such experiment" in err and "unknown robot" in err and "Traceback" not in err
    assert main(["campaign", str(tmp_path / "missing.yaml")]) == 2
    assert "no such campaign file" in capsys.readouterr().err


def test_parameters_substitute_in_place(tmp_path):
    text = XDL.read_text(encoding="utf-8")
    out = substitute_parameters(text, {"temperature": "70 °C", "solute_mass": "33 g"}, str(XDL))
    assert len(out.splitlines()) == len(text.splitlines())  # file:line still points into the experiment
    changed = [(a, b) for a, b in zip(text.splitlines(), out.splitlines()) if a != b]
    assert len(changed) == 2 and all("<Parameter" in b for _, b in changed)
    experiment = parse_string(out, "x.xdl")
    assert experiment.parameters["temperature"].value == 70.0 and experiment.parameters["solute_mass"].value == 33.0
    with pytest.raises(InputError, match="'colour' is not declared"):
        substitute_parameters(text, {"colour": "red"}, "x.xdl")
