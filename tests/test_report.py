"""report.html: what a run record's page shows, derived from the record alone; a campaign's page."""

import json
import re
import shutil
from pathlib import Path

import pytest

from chembt.chemistry import solubility_g_per_100g
from chembt.cli import main
from chembt.errors import InputError
from chembt.report import (
    REPORT_NAME,
    load_run,
    render_campaign,
    render_run,
    write_report,
)
from chembt.report.derive import (
    intervals,
    node_stats,
    steps,
    truth_rows,
    turbidity_points,
)
from chembt.report.page import reference_of

RECORD = Path(__file__).parent / "data" / "nacl_record"


def write_record(directory: Path, events: list[dict], summary: dict | None = None) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events), encoding="utf-8")
    if summary is not None:
        (directory / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    return directory


TREE = {
    "t": 0.0,
    "kind": "tree",
    "nodes": [
        {"id": "root", "name": "exp", "type": "Sequence", "parent": None, "skill": None},
        {"id": "g1", "name": "step 0: move", "type": "Sequence", "parent": "root", "skill": None},
        {"id": "r1", "name": "retry x3", "type": "Retry", "parent": "g1", "skill": None},
        {
            "id": "m1",
            "name": "constrained_move",
            "type": "ConstrainedMove",
            "parent": "r1",
            "skill": "constrained_move",
        },
        {"id": "g2", "name": "step 1: look", "type": "Sequence", "parent": "root", "skill": None},
        {
            "id": "o1",
            "name": "observe_turbidity dish",
            "type": "ObserveTurbidity",
            "parent": "g2",
            "skill": "observe_turbidity",
            "until": True,
        },
    ],
}


def status(t, node_id, name, state, skill=None, message=None):
    e = {"t": t, "kind": "status", "id": node_id, "node": name, "status": state}
    if skill:
        e["skill"], e["run"] = skill, 1
    if message:
        e["message"] = message
    return e


def synthetic_events():
    """A move that fails once and is retried, then a look whose condition is not met, then a fault."""
    return [
        {"t": 0.0, "kind": "run_start"},
        TREE,
        status(0.0, "root", "exp", "RUNNING"),
        status(0.0, "g1", "step 0: move", "RUNNING"),
        status(0.0, "r1", "retry x3", "RUNNING"),
        status(0.0, "m1", "constrained_move", "RUNNING", "constrained_move"),
        {"t": 0.0, "kind": "command", "device": "arm", "command": "follow"},
        status(2.0, "m1", "constrained_move", "FAILURE", "constrained_move", "tracking lost"),
        {"t": 2.0, "kind": "retry", "node": "retry x3", "attempt": 2, "of": 3, "reason": "tracking lost"},
        status(2.5, "m1", "constrained_move", "RUNNING", "constrained_move"),
        {"t": 2.5, "kind": "command", "device": "arm", "command": "follow"},
        status(5.5, "m1", "constrained_move", "SUCCESS", "constrained_move", "moved in 3.0 s"),
        status(5.5, "r1", "retry x3", "SUCCESS"),
        status(5.5, "g1", "step 0: move", "SUCCESS"),
        status(5.5, "g2", "step 1: look", "RUNNING"),
        status(5.5, "o1", "observe_turbidity dish", "RUNNING", "observe_turbidity"),
        {
            "t": 6.0,
            "kind": "reading",
            "device": "hotplate",
            "quantity": "probe_temperature",
            "value": 22.5,
            "unit": "°C",
        },
        {"t": 7.0, "kind": "turbidity", "value": 120.0, "water_added_g": 3.0, "temperature_c": 22.4},
        status(7.0, "o1", "observe_turbidity dish", "FAILURE", "observe_turbidity", "not dissolved"),
        {"t": 7.5, "kind": "fault", "reason": "hotplate (port /dev/ttyUSB0): no reply", "source": "skill"},
        status(7.5, "g2", "step 1: look", "FAILURE"),
        status(7.5, "root", "exp", "FAILURE"),
        {"t": 8.0, "kind": "run_end", "outcome": "aborted"},
    ]


SUMMARY = {
    "experiment": "trees/x.xdl",
    "outcome": "aborted",
    "reason": "hotplate (port /dev/ttyUSB0): no reply",
    "results": {
        "solubility": {
            "solute": "nacl",
            "solubility_g_per_100g": 35.0,
            "literature_g_per_100g": 36.0,
            "error_pct": -2.78,
            "solute_g": 10.5,
            "water_g": 30.0,
            "temperature_c": 22.0,
        }
    },
    "sim_time_s": 8.0,
    "wall_time_s": 1.0,
    "simulation": {"solute_g": 10.47, "water_g": 29.9},
}


def test_each_node_gets_its_final_status_time_and_starts(tmp_path):
    run = load_run(write_record(tmp_path / "run", synthetic_events(), SUMMARY))
    roots, stats = node_stats(run)
    assert roots == ["root"] and stats["root"].children == ["g1", "g2"]
    move = stats["m1"]
    assert (move.status, move.attempts, move.time_s, move.message) == (
        "SUCCESS",
        2,
        pytest.approx(5.0),
        "moved in 3.0 s",
    )
    assert stats["o1"].status == "FAILURE" and stats["o1"].time_s == pytest.approx(1.5)
    assert [(s.name, s.status) for s in steps(run)] == [("step 0: move", "SUCCESS"), ("step 1: look", "FAILURE")]
    outcomes = [(i.node, i.outcome) for i in intervals(run)]
    assert outcomes == [
        ("constrained_move", "FAILURE"),
        ("constrained_move", "SUCCESS"),
        ("observe_turbidity dish", "NOT_YET"),
    ]


def test_the_page_shows_outcome_results_truth_steps_tree_timeline_and_plots(tmp_path):
    run = load_run(write_record(tmp_path / "run", synthetic_events(), SUMMARY))
    text = render_run(run)
    assert '<span class="badge aborted">aborted</span> hotplate (port /dev/ttyUSB0): no reply' in text
    assert re.search(
        r"solubility \(g per 100 g water\)</td><td class=\"num\">35\.000</td><td class=\"num\">36\.000</td><td>-2\.78 %",
        text,
    )
    assert "Against the simulator's truth" in text
    assert {k: (m, t) for k, m, t in truth_rows(SUMMARY)} == {"solute_g": (10.5, 10.47), "water_g": (30.0, 29.9)}
    with_drawn = {
        **SUMMARY,
        "simulation": {"seed": 3, "parameters": {"thermal": {"probe_offset_c": 0.4}}, "truth": SUMMARY["simulation"]},
    }
    assert truth_rows(with_drawn) == truth_rows(SUMMARY)  # the seed and what was drawn are not results
    assert "+0.030 (+0.29 %)" in text  # solute: measured 10.5 against the truth 10.47
    assert text.count('id="node-') == 6 and "2 starts" in text  # the retried move started twice
    timeline = text[text.index('<section id="timeline"') : text.index('<section id="plots"')]
    assert timeline.count('class="bar"') == 2 + 3  # two steps, three skill runs
    assert "condition not met yet" in timeline and timeline.count('class="fault"') == 2  # the retry and the fault
    assert timeline.count("arm follow at") == 2
    assert [m for m in re.findall(r"data-plot=\"([^\"]+)\"", text)] == ["turbidity", "temperature"]
    assert not re.search(r"(src|href|url)\s*[=(]\s*[\"']?https?:", text) and "<link" not in text  # nothing to fetch


def test_the_recorded_nacl_run_renders_every_part():
    run = load_run(RECORD)
    text = render_run(run)
    trees = [e for e in run.events if e["kind"] == "tree"]
    assert len(trees) == 2 and text.count('id="node-') == len(
        trees[-1]["nodes"]
    )  # the tree once the plan added its steps
    assert "36.024" in text and "35.992" in text  # the result against the literature
    steps_table = text[text.index('<section id="steps"') : text.index('<section id="tree"')]
    assert steps_table.count("<tr><td>") == 8  # the look-around, the plan, six steps of the experiment
    assert re.findall(r"data-plot=\"([^\"]+)\"", text) == ["pour curves", "turbidity", "temperature"]
    assert turbidity_points(run)[1] == (pytest.approx(27.55), pytest.approx(131.66, abs=0.01))
    assert "condition not met yet" in text  # the loop's first look


def test_a_campaign_page_covers_every_run_and_links_their_pages(tmp_path):
    campaign = tmp_path / "campaign"
    shutil.copytree(RECORD, campaign / "seed0")
    write_record(campaign / "seed1", synthetic_events(), SUMMARY)
    (campaign / "notes").mkdir()  # not a run: ignored
    target = write_report(campaign)
    assert target == campaign / REPORT_NAME
    text = target.read_text(encoding="utf-8")
    assert "1 of 2 runs done" in text and 'href="seed0/report.html"' in text and 'href="seed1/report.html"' in text
    assert (campaign / "seed0" / REPORT_NAME).is_file() and (campaign / "seed1" / REPORT_NAME).is_file()
    assert "mean absolute" in render_campaign(campaign)
    shutil.copytree(
        campaign / "seed1", campaign / "seed1.attempt1"
    )  # a retried run's first attempt: not a run of its own
    page = write_report(campaign, out=tmp_path / "campaign.html")  # the page beside the folder links into it
    assert "1 of 2 runs done" in page.read_text() and 'href="campaign/seed0/report.html"' in page.read_text()


def test_bad_records_are_named_with_file_and_line(tmp_path):
    with pytest.raises(InputError, match="no such run record"):
        load_run(tmp_path / "missing")
    events = [json.dumps(e) for e in synthetic_events()]
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "events.jsonl").write_text("\n".join(events[:3] + ["{not json"] + events[3:]) + "\n")
    with pytest.raises(InputError, match=r"events\.jsonl:4"):
        load_run(broken)
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "events.jsonl").write_text("\n".join(events[:5]) + "\n" + events[5][:20])  # killed mid-line, no summary
    run = load_run(cut)
    assert (
        len(run.events) == 5
        and any("cut off" in w for w in run.warnings)
        and any("no summary" in w for w in run.warnings)
    )
    assert 'class="warn"' in render_run(run)


def test_chembt_report_writes_the_page_and_refuses_what_is_no_record(tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(RECORD, run)
    assert main(["report", str(run)]) == 0
    assert (run / REPORT_NAME).is_file() and f"report: {run / REPORT_NAME}" in capsys.readouterr().out
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "neither a run record" in capsys.readouterr().err


def test_a_bench_result_is_compared_with_the_handbook_and_a_simulated_one_with_its_truth():
    """No simulation block (a real bench): the handbook at the temperature measured; in simulation the seed's truth;
    a substance without a curve (a new compound): no reference, no error."""
    measured = {"solute": "nacl", "solubility_g_per_100g": 36.5, "temperature_c": 20.0}
    handbook = solubility_g_per_100g("nacl", 20.0)
    assert reference_of({}, measured) == (pytest.approx(handbook), pytest.approx(100.0 * (36.5 - handbook) / handbook))
    simulated = {"simulation": {"truth": {"solubility_g_per_100g": 33.0}}}
    assert reference_of(simulated, measured) == (33.0, pytest.approx(100.0 * 3.5 / 33.0))
    assert reference_of({}, {**measured, "solute": "mystery"}) == (None, None)
