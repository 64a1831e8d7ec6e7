"""A simulated run's measurement is compared with the sample's own truth, not the handbook it deviates from."""

import json

from chembt.cli.run import truth_line
from chembt.report.page import reference_of

RESULTS = {"solubility": {"solubility_g_per_100g": 33.0, "solute": "nacl", "temperature_c": 20.0}}


def summary_with_truth(truth: float | None, handbook: float | None) -> dict:
    block = {"seed": 0, "parameters": {}}
    if truth is not None:
        block["truth"] = {"solubility_g_per_100g": truth, "handbook_g_per_100g": handbook}
    return {"results": RESULTS, "simulation": block}


def test_truth_line_names_the_truth_the_error_and_the_handbook(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps(summary_with_truth(30.0, 35.9)), encoding="utf-8")
    line = truth_line(tmp_path, RESULTS)
    assert line == "the simulated sample's truth 30.00 g per 100 g water (measured 10.0 % off); the handbook's 35.90"


def test_truth_line_is_silent_without_a_simulation_block_or_a_record(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"results": RESULTS}), encoding="utf-8")
    assert truth_line(tmp_path, RESULTS) is None
    assert truth_line(tmp_path / "missing", RESULTS) is None


def test_report_compares_with_the_truth_where_the_simulator_gave_one():
    reference, error = reference_of(summary_with_truth(30.0, 35.9), RESULTS["solubility"])
    assert reference == 30.0 and abs(error - 10.0) < 1e-9
    literature = {**RESULTS["solubility"], "literature_g_per_100g": 36.0, "error_pct": -8.3}
    # an old record's own literature figure: the error is recomputed from it (the record kept it rounded)
    assert reference_of({"results": {}}, literature) == (36.0, 100.0 * (33.0 - 36.0) / 36.0)
