"""What this bench can execute: a verdict and a reason per step; validate --lab shows them, plan and run refuse."""

import copy

import pytest

from chembt.cli import main
from chembt.errors import InputError
from chembt.resources import tree_file
from chembt.world.capability import EXECUTABLE, executability, require_executable
from chembt.world.layout import load_lab
from chembt.xdl import parse_string

LAB = str(tree_file("labs/paper_lab.yaml"))

MIXED = """<Synthesis>
  <Hardware><Component id="dish" type="petri_dish"/><Component id="filter" type="filter"/></Hardware>
  <Reagents><Reagent name="water" density="0.998 g/mL"/><Reagent name="sodium chloride" solid="true"/></Reagents>
  <Procedure>
    <AddSolid vessel="dish" reagent="sodium chloride" mass="2 g"/>
    <Add vessel="dish" reagent="water" volume="10 mL"/>
    <Filter vessel="filter"/>
    <Evaporate vessel="dish" pressure="50 mbar"/>
    <Add vessel="dish" reagent="water" amount="2 eq"/>
    <Transfer from_vessel="dish" to_vessel="filter" volume="all"/>
    <Repeat repeats="2"><Stir vessel="dish" time="1 min"/><WashSolid vessel="filter" solvent="water"/></Repeat>
    <Async pid="a"><Wait time="1 s"/></Async>
    <Monitor vessel="dish" quantity="pH" min="7"/>
    <Stir vessel="dish" time="1 min"/>
  </Procedure>
</Synthesis>"""


@pytest.fixture(scope="module")
def lab():
    return load_lab(LAB)


def reasons(text, lab):
    return [(v.step.name, v.step.line, v.reason) for v in executability(parse_string(text, source="mixed.xdl"), lab)]


def test_a_reason_for_every_step_that_cannot_run(lab):
    found = reasons(MIXED, lab)
    assert found == [
        ("AddSolid", 5, ""),
        ("Add", 6, ""),
        ("Filter", 7, "Filter: paper_lab has no filter"),
        ("Evaporate", 8, "Evaporate: paper_lab has no rotary evaporator"),
        ("Add", 9, "Add: 2 eq needs the amount one equivalent stands for; give a mass, a volume or moles"),
        (
            "Transfer",
            10,
            'Transfer: volume="all": this bench pours a measured amount; give the volume or the mass to pour',
        ),
        ("Repeat", 11, "Repeat: its step WashSolid at line 11 cannot run here"),
        ("Stir", 11, ""),
        ("WashSolid", 11, "WashSolid: paper_lab has no filter"),
        ("Async", 12, "Async: this bench runs one step at a time (no steps in the background)"),
        ("Wait", 12, ""),
        ("Monitor", 13, 'Monitor: this bench observes turbidity only, not "pH"'),
        ("Stir", 14, ""),
    ]


def test_the_reason_follows_the_lab(lab):
    bare = copy.copy(lab)
    bare.devices = {k: d for k, d in lab.devices.items() if "hotplate" not in d.roles}
    text = MIXED.replace(
        '<Stir vessel="dish" time="1 min"/>\n  </Procedure>',
        '<HeatChill vessel="dish" temp="50 °C" time="1 min"/>\n  </Procedure>',
    )
    last = reasons(text, bare)[-1]
    assert last[0] == "HeatChill" and last[2] == "HeatChill: paper_lab has no hotplate (heater)"


def test_every_executable_step_of_the_bench_file_runs_here(lab):
    from chembt.xdl import parse_file

    experiment = parse_file(tree_file("bench_steps_alum.xdl"))
    assert all(v.executable for v in executability(experiment, lab))
    assert {s.name for s in experiment.walk()} == set(EXECUTABLE)  # all of them, in one file
    require_executable(experiment, lab)  # nothing raised


def test_require_executable_lists_them_all_at_once(lab):
    with pytest.raises(InputError) as info:
        require_executable(parse_string(MIXED, source="mixed.xdl"), lab)
    lines = [d.location.line for d in info.value.diagnostics]
    assert lines == [7, 8, 9, 10, 11, 12, 13]  # the Repeat's own echo of its WashSolid is not listed twice
    assert str(info.value.diagnostics[0]) == "mixed.xdl:7:5: cannot run on paper_lab: Filter: paper_lab has no filter"


def write(tmp_path, text):
    path = tmp_path / "mixed.xdl"
    path.write_text(text)
    return path


def test_validate_with_a_lab_says_per_step_why_not(capsys, tmp_path):
    path = write(tmp_path, MIXED)
    code = main(["validate", str(path), "--lab", LAB])
    out, err = capsys.readouterr()
    assert code == 2 and "Traceback" not in out + err
    lines = out.splitlines()
    assert lines[0].startswith(f"{path}: valid XDL; checked against lab paper_lab")
    assert any(
        line.startswith(" 7  Filter vessel=filter") and line.endswith("!! cannot run: Filter: paper_lab has no filter")
        for line in lines
    )
    assert any(line.startswith(" 6  Add vessel=dish reagent=water volume=10 mL  => dish") for line in lines)
    assert f"{path}:8:5: Evaporate: paper_lab has no rotary evaporator" in err.splitlines()
    assert err.splitlines()[-1] == "7 errors: 8 of 13 steps cannot run on paper_lab"


def test_validate_says_what_the_lab_lacks_for_a_step_it_could_do(capsys, tmp_path):
    text = MIXED.replace(
        '<Reagent name="sodium chloride" solid="true"/>',
        '<Reagent name="sodium chloride" solid="true"/><Reagent name="urea"/>',
    )
    text = text.replace(
        '<Stir vessel="dish" time="1 min"/>\n  </Procedure>',
        '<AddSolid vessel="dish" reagent="urea" mass="1 g"/>\n  </Procedure>',
    )
    code = main(["validate", str(write(tmp_path, text)), "--lab", LAB])
    out, err = capsys.readouterr()
    assert code == 2 and 'reagent "urea"' in err
    assert any(
        '!! cannot run: AddSolid: no container in lab paper_lab holds reagent "urea"' in line
        for line in out.splitlines()
    )


def test_validate_with_a_lab_where_everything_runs(capsys):
    code = main(["validate", str(tree_file("bench_steps_alum.xdl")), "--lab", LAB])
    out, err = capsys.readouterr()
    assert code == 0 and err == "" and out.splitlines()[-1] == "every step can run on paper_lab"


@pytest.mark.parametrize("command", [["plan"], ["run", "--max-sim-time", "60"]])
def test_plan_and_run_refuse_with_every_step_listed(capsys, tmp_path, command):
    path = write(tmp_path, MIXED)
    code = main([command[0], str(path), *command[1:]])
    _, err = capsys.readouterr()
    assert code == 2 and "Traceback" not in err
    listed = [line for line in err.splitlines() if "cannot run on paper_lab" in line]
    assert [line.split(":")[1] for line in listed] == ["7", "8", "9", "10", "11", "12", "13"]
