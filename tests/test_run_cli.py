"""``chembt run`` / ``chembt tree`` / ``chembt skills``: exit codes, messages without tracebacks, records kept."""

import json
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import pytest

from chembt.cli import main
from chembt.resources import tree_file
from chembt.world.layout import load_lab


def write_plan(path, *goals, experiment="cli test"):
    plan = {
        "experiment": experiment,
        "lab": "paper_lab",
        "robot": "panda8",
        "seed": 0,
        "goals": [{"step": i, "description": d, "items": items} for i, (d, items) in enumerate(goals)],
    }
    path.write_text(json.dumps(plan))
    return str(path)


def action(name, **args):
    return {"type": "action", "name": name, "args": args}


def test_run_a_plan_to_done(tmp_path, capsys):
    plan = write_plan(tmp_path / "plan.json", ("stir", [action("stir", speed_rpm=250, duration_s=5)]))
    assert main(["run", plan, "--record", str(tmp_path / "rec")]) == 0
    out = capsys.readouterr().out
    assert "step 0: stir" in out and "stir 250 rpm 5 s: done" in out and "done: every step finished" in out
    summary = json.loads((tmp_path / "rec" / "summary.json").read_text())
    assert summary["outcome"] == "done" and summary["experiment"] == "cli test"
    # the simulator's truth goes in a block of its own after the run: the seed and what was drawn, not results
    simulation = summary["simulation"]
    assert simulation["seed"] == 0 and "thermal" in simulation["parameters"]
    assert "truth" not in simulation  # a stir measures nothing
    assert "simulation" not in summary["results"]


def test_the_simulation_block_holds_the_true_solubility_at_the_true_temperature():
    from chembt.chemistry import solubility_g_per_100g
    from chembt.sim import SimBackend

    backend = SimBackend(load_lab(tree_file("labs/paper_lab.yaml")), seed=3)
    try:
        offset = backend.parameters["thermal"]["probe_offset_c"]
        results = {"temperature_c": 21.0, "solubility_g_per_100g": 35.0, "solubility": {"solute": "sodium chloride"}}
        truth = backend.truth.simulation_block(results)["truth"]
        sample = backend.truth.solubility_g_per_100g("sodium chloride", 21.0 - offset)  # the seed's, not the handbook's
    finally:
        backend.close()
    assert truth["temperature_c"] == round(21.0 - offset, 2)
    assert truth["solubility_g_per_100g"] == round(sample, 4)
    assert truth["handbook_g_per_100g"] == round(solubility_g_per_100g("sodium chloride", 21.0 - offset), 4)
    assert truth["solubility_g_per_100g"] != truth["handbook_g_per_100g"]


def test_the_result_line_names_the_solubility_measured_or_the_crystals():
    from chembt.cli.run import result_line

    # the measurement alone: the simulated truth is printed on a line of its own after the run (truth_line)
    solubility = {"solute": "sucrose", "solubility_g_per_100g": 192.484, "temperature_c": 22.05}
    assert result_line({"solubility": solubility}) == "192.48 g sucrose per 100 g water at 22.1 °C"
    coarse = solubility | {"water_g": 15.0, "water_source": "the pours' readings (the dish's scale)"}
    assert result_line({"solubility": coarse}).endswith("; water 15.00 g from the pours' readings (the dish's scale)")
    report = {
        "dissolved_hot": True,
        "dissolved_at_c": 61.3,
        "crystals_observed": False,
        "crystals_at_c": None,
        "turbidity_rise_pct": None,
    }
    assert (
        result_line({"recrystallisation": report})
        == "recrystallisation: dissolved hot at 61.3 °C, no crystals observed"
    )
    assert result_line({"turbidity": 60.1}) is None  # nothing measured to report


def test_an_aborted_run_exits_4_and_keeps_its_record(tmp_path, capsys):
    plan = write_plan(
        tmp_path / "plan.json", ("heat the empty dish", [action("heat", temperature_c=40, probe_check=20)])
    )
    assert main(["run", plan, "--record", str(tmp_path / "rec")]) == 4
    err = capsys.readouterr().err
    assert "aborted safely" in err and "is the probe in the medium?" in err and "Traceback" not in err
    summary = json.loads((tmp_path / "rec" / "summary.json").read_text())
    assert summary["outcome"] == "aborted" and "probe" in summary["reason"]
    kinds = [json.loads(line)["kind"] for line in (tmp_path / "rec" / "events.jsonl").read_text().splitlines()]
    assert "safe_stop" in kinds and kinds.count("reading") > 20


@pytest.mark.parametrize(
    "content, words",
    [
        ("{not json", ["plan.json:1:2", "not JSON"]),
        ('{"goals": []}', ["plan.json", "not a chembt plan", "experiment"]),
        (None, ["no such plan file"]),
    ],
)
def test_bad_plan_files_exit_2_naming_the_file(tmp_path, capsys, content, words):
    path = tmp_path / "plan.json"
    if content is not None:
        path.write_text(content)
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words) and "Traceback" not in err


def test_a_record_directory_holds_one_run(tmp_path, capsys):
    """A second run into a directory that holds a record exits 2 at once and leaves the first record as it was."""
    plan = write_plan(tmp_path / "plan.json", ("stir", [action("stir", speed_rpm=250, duration_s=2)]))
    record = tmp_path / "rec"
    assert main(["run", plan, "--record", str(record)]) == 0
    events = (record / "events.jsonl").read_text()
    capsys.readouterr()
    assert main(["run", plan, "--record", str(record)]) == 2
    err = capsys.readouterr().err
    assert f"--record {record}: it already holds a run's record" in err and "Traceback" not in err
    assert (record / "events.jsonl").read_text() == events
    (tmp_path / "file").write_text("x")
    assert main(["run", plan, "--record", str(tmp_path / "file")]) == 2


def test_bad_actions_exit_2_before_anything_runs(tmp_path, capsys):
    plan = write_plan(tmp_path / "plan.json", ("bad", [action("stir", speed_rpm="fast"), action("levitate")]))
    assert main(["run", plan, "--record", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err
    assert "skill stir (step 0 (bad), item 1)" in err and "'speed_rpm'" in err and "no skill 'levitate'" in err
    assert not (tmp_path / "rec" / "summary.json").exists()


def test_bad_experiment_and_lab_exit_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "missing.xdl")]) == 2
    assert main(["tree", write_plan(tmp_path / "p.json", ("x", [])), "--lab", str(tmp_path / "nolab.yaml")]) == 2
    assert main(["run", write_plan(tmp_path / "p.json", ("x", [])), "--backend", "real", "--gui"]) == 2
    assert main(["run", write_plan(tmp_path / "p.json", ("x", [])), "--attempts", "0"]) == 2
    assert main(["run", write_plan(tmp_path / "p.json", ("x", [])), "--max-sim-time", "-5"]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_tree_formats(tmp_path, capsys):
    plan = write_plan(
        tmp_path / "plan.json",
        ("stir", [action("stir", speed_rpm=250, duration_s=5)]),
        ("wait", [action("wait", duration_s=3)]),
        experiment="two steps",
    )
    assert main(["tree", plan]) == 0
    assert "step 1: wait" in capsys.readouterr().out
    assert main(["tree", plan, "--format", "btcpp-xml"]) == 0
    xml = ET.fromstring(capsys.readouterr().out)
    assert xml.get("BTCPP_format") == "4" and xml.find("BehaviorTree").get("ID") == "two_steps"
    assert main(["tree", plan, "--format", "dot", "--out", str(tmp_path / "t.dot")]) == 0
    assert (tmp_path / "t.dot").read_text().startswith("digraph")


def test_tree_of_a_btcpp_file_shows_the_phases_and_exports_again(tmp_path, capsys):
    from chembt.resources import tree_file

    assert main(["tree", str(tree_file("move_beaker.xml"))]) == 0
    out = capsys.readouterr().out
    assert "look again at nacl_beaker" in out and "close and check the grasp" in out and "retreat" in out
    assert (
        main(["tree", str(tree_file("move_beaker.xml")), "--format", "btcpp-xml", "--out", str(tmp_path / "again.xml")])
        == 0
    )
    xml = ET.parse(tmp_path / "again.xml").getroot()
    assert (
        xml.get("main_tree_to_execute") == "move_beaker"
        and xml.find(".//SubTree[@ID='pick']").get("vessel") == "nacl_beaker"
    )
    assert main(["tree", str(tmp_path / "again.xml")]) == 0  # what it exports loads again
    assert "close and check the grasp" in capsys.readouterr().out


def test_skills_list(capsys):
    assert main(["skills", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("constrained_move", "pick", "place", "stir", "heat", "wait", "tare"):
        assert name in out


def test_ctrl_c_halts_a_run_safely(tmp_path):
    plan = write_plan(
        tmp_path / "plan.json",
        ("heat and wait", [action("heat", temperature_c=50, active=False), action("wait", duration_s=36000)]),
    )
    # the run must hear Ctrl-C even where pytest itself was started in the background (a shell's `&` makes its
    # children ignore SIGINT, and Python then installs no handler: the run went on to its 6 h limit)
    proc = subprocess.Popen(
        [sys.executable, "-m", "chembt", "run", plan, "--record", str(tmp_path / "rec")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    events = tmp_path / "rec" / "events.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (events.exists() and '"wait 36000 s"' in events.read_text()):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 4, err
    assert "interrupted (Ctrl-C)" in err and "Traceback" not in err
    summary = json.loads((tmp_path / "rec" / "summary.json").read_text())
    assert summary["outcome"] == "aborted" and summary["reason"] == "interrupted (Ctrl-C)"
    lines = [json.loads(line) for line in events.read_text().splitlines()]
    assert [e for e in lines if e.get("command") == "stop_heater"]  # the heater was switched off on the way out


def test_no_plan_exits_3_and_leaves_the_lab_safe(tmp_path, capsys, monkeypatch):
    import chembt.cli.run as run_module
    from chembt.errors import NoPlanError

    stops = []

    def no_plan(experiment, lab, robot_name, seed, source):
        raise NoPlanError(f"no plan for step 1 at {source}:33: the salt is out of reach")

    real_backend = run_module.make_backend

    def watched_backend(args, lab, robot_name):
        backend = real_backend(args, lab, robot_name)
        original = backend.safe_stop
        backend.safe_stop = lambda: (stops.append(True), original())[1]  # safe_stop returns the failed stops
        return backend

    monkeypatch.setattr(run_module, "plan_for", no_plan)
    monkeypatch.setattr(run_module, "make_backend", watched_backend)
    assert main(["run", "--no-perception", "--record", str(tmp_path / "rec")]) == 3
    err = capsys.readouterr().err
    assert "solubility_nacl.xdl:33: the salt is out of reach" in err and "Traceback" not in err
    assert stops


def test_a_run_that_measured_no_solubility_still_records_the_truth_of_what_stayed_undissolved(tmp_path):
    """A blind search that filled the dish ends with a bound ("below 10 g per 100 g"): the simulation block then
    holds each undissolved solid's true solubility at its vessel's true temperature, to check the bound against."""
    import yaml

    from chembt.sim import SimBackend

    data = yaml.safe_load(tree_file("labs/paper_lab.yaml").read_text(encoding="utf-8"))
    for vessel in data["vessels"]:
        if vessel["id"] == "dish":
            vessel["contents"] = {"nacl": "20 g", "water": "20 mL"}
    lab_file = tmp_path / "lab.yaml"
    lab_file.write_text(yaml.safe_dump(data), encoding="utf-8")
    backend = SimBackend(load_lab(lab_file), seed=2)
    try:
        truth = backend.truth.simulation_block({})["truth"]["undissolved"]
        dish = truth["dish"]
        expected = backend.truth.solubility_g_per_100g("nacl", dish["temperature_c"])
    finally:
        backend.close()
    assert set(truth) == {"dish"}  # the stocks hold no water, the water beaker no solid
    assert dish["water_g"] == pytest.approx(20.0, rel=0.05)  # the layout's fills, as the seed drew them
    assert dish["solids"]["nacl"]["undissolved_g"] == pytest.approx(20.0, rel=0.05)
    assert dish["solids"]["nacl"]["solubility_g_per_100g"] == pytest.approx(expected, rel=1e-3)
