"""Real campaigns on a local Ray: a short experiment with a substituted XDL parameter, resumed and shown by
``chembt campaign status``; and faults injected into the hotplate over serial, each run ending aborted safely."""

import json

import pytest

from chembt.bt.record import read_events
from chembt.campaign.store import read_csv
from chembt.cli import main
from chembt.resources import tree_file

pytestmark = pytest.mark.slow
EXPERIMENT = tree_file("campaigns/heat_stir_check.xdl")


def test_a_small_campaign_runs_resumes_and_reports(tmp_path, capsys):
    path = tmp_path / "small.yaml"
    path.write_text(
        f"name: small\nruns:\n  experiments: [{EXPERIMENT}]\n  seeds: [3]\n"
        f"  parameters: {{temperature: [31 °C]}}\ntimeout: 10 min\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--workers", "1", "--out", str(out)]) == 0
    rows = read_csv(out / "results.csv")
    assert len(rows) == 1 and rows[0]["outcome"] == "done" and rows[0]["ok"] == "True"
    assert json.loads(rows[0]["parameters"]) == {"temperature": "31 °C"} and rows[0]["seed"] == "3"
    record = out / rows[0]["record"]
    summary = json.loads((record / "summary.json").read_text())
    assert summary["outcome"] == "done"
    heats = [e for e in read_events(record) if e.get("kind") == "heat_start"]
    assert heats and heats[0]["setpoint_c"] == pytest.approx(31.0)  # the campaign's value, not the XDL's 35 °C
    assert (out / "success_per_cell.png").is_file() and (out / "report.html").is_file()
    capsys.readouterr()
    assert main(["campaign", "status", str(out)]) == 0
    assert "1 done, 0 failed, 0 pending of 1 runs" in capsys.readouterr().out
    assert main(["campaign", str(path), "--workers", "1", "--out", str(out)]) == 0  # nothing missing: nothing runs
    assert "1 already in" in capsys.readouterr().err


def test_injected_faults_end_aborted_safely_with_complete_records(tmp_path):
    path = tmp_path / "faults.yaml"
    path.write_text(
        f"name: f\nruns:\n  experiments: [{EXPERIMENT}]\n  seeds: [0]\ntimeout: 10 min\n"
        "faults:\n  kinds: [disconnect, stuck_stirrer]\n  devices: [hotplate]\n  window: [40 s, 100 s]\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--workers", "2", "--out", str(out)]) == 0
    rows = read_csv(out / "results.csv")
    assert sorted(json.loads(r["fault"])["kind"] for r in rows) == ["disconnect", "stuck_stirrer"]
    for row in rows:
        assert row["outcome"] == "aborted" and row["fault_hit"] == "True" and row["safe_stop"] == "True", row
        summary = json.loads((out / row["record"] / "summary.json").read_text())
        fault = summary["fault"]
        assert fault["kind"] == json.loads(row["fault"])["kind"] and fault["hit"] and fault["safe"]
        assert not any(d["heater_on"] or d["stirrer_on"] for d in fault["emulator"]["final"].values())
        assert fault["arm_stopped"]
        assert read_events(out / row["record"])  # every line parses
    counts = json.loads((out / "summary.json").read_text())["faults"]
    assert counts["injected"] == counts["hit"] == counts["safe_stops"] == counts["records_complete"] == 2
