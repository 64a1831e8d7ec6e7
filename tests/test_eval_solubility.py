"""tools/eval_solubility.py without running the simulator: its arguments, its experiments, its rows."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))

import eval_solubility as E  # noqa: E402

from chembt.chemistry import solubility_g_per_100g  # noqa: E402
from chembt.cli import main as chembt  # noqa: E402


def test_arguments_name_solutes_temperatures_and_seeds():
    args = E.parse_args(["--solutes", "nacl,potassium nitrate,mystery", "--temperatures", "20,50", "--seeds", "0-2,7"])
    assert args.solute_list == ["nacl", "kno3", "mystery"]
    assert args.temperature_list == [20.0, 50.0] and args.seed_list == [0, 1, 2, 7]
    assert E.parse_args(["--trials", "3", "--seed", "4"]).seed_list == [4, 5, 6]
    for bad in (["--solutes", "unobtainium"], ["--solutes", "water"], ["--seeds", "a-b"], ["--temperatures", "hot"]):
        with pytest.raises(SystemExit) as exc:
            E.parse_args(bad)
        assert exc.value.code == 2


def test_a_generated_experiment_is_valid_on_its_generated_lab(tmp_path):
    """Hot: AddSolid, HeatChillToTemp of the dry powder, water until dissolved; the mass from the handbook only."""
    job = E.payload("kno3", 50.0, 3, 28.0, "panda8")
    assert job["solute_g_planned"] == pytest.approx(solubility_g_per_100g("kno3", 50.0) * 0.28, abs=0.05)
    assert "HeatChillToTemp" in job["experiment_text"] and "solubility_estimate" not in job["experiment_text"]
    assert E.payload("mystery", 20.0, 0, 28.0, "panda8")["solute_g_planned"] == E.MYSTERY_G
    xdl, lab = tmp_path / job["experiment_name"], tmp_path / job["lab_name"]
    xdl.write_text(job["experiment_text"], encoding="utf-8")
    lab.write_text(job["lab_text"], encoding="utf-8")
    assert chembt(["validate", str(xdl), "--lab", str(lab)]) == 0


def test_a_row_has_the_measurement_the_truth_and_the_handbook():
    summary = {
        "outcome": "done",
        "results": {
            "solubility_g_per_100g": 38.0,
            "temperature_c": 21.0,
            "solubility": {"solute_g": 10.0, "water_g": 26.3, "evaporated_g": 0.4, "end_point": "extrapolated"},
        },
        "simulation": {"seed": 2, "truth": {"solubility_g_per_100g": 40.0, "temperature_c": 20.9}},
    }
    row = E.row_of("nacl", 20.0, 2, 10.0, {"summary": summary, "wall_time_s": 90.0}, None)
    assert row["measured_g_per_100g"] == 38.0 and row["truth_g_per_100g"] == 40.0
    assert row["error_vs_truth_pct"] == pytest.approx(5.0)
    assert row["handbook_g_per_100g"] == pytest.approx(solubility_g_per_100g("nacl", 21.0), abs=1e-3)
    failed = E.row_of("mystery", 50.0, 1, 6.0, None, "chembt run crashed")
    assert failed["measured_g_per_100g"] is None and failed["handbook_g_per_100g"] is None
    assert failed["error_vs_truth_pct"] is None and failed["outcome"] == "crashed"
    assert failed["upper_bound_g_per_100g"] is None and failed["bound_holds"] is None
    full = {
        "outcome": "aborted",
        "reason": "DeviceError: observe_turbidity: the dish holds no more water (59.2 g in it) and the mystery has "
        "not dissolved: its solubility is below 10.4 g per 100 g water; weigh less solute",
        "results": {},
        "simulation": {"truth": {"undissolved": {"dish": {"solids": {"mystery": {"solubility_g_per_100g": 7.5}}}}}},
    }
    bounded = E.row_of("mystery", 20.0, 0, 6.0, {"summary": full, "wall_time_s": 60.0}, None)
    assert bounded["truth_g_per_100g"] == 7.5 and bounded["upper_bound_g_per_100g"] == 10.4
    assert bounded["bound_holds"] is True and bounded["error_vs_truth_pct"] is None  # a bound, not a measurement
    table = E.table([row, failed], ["nacl", "mystery"], [20.0, 50.0])
    assert "nacl" in table and "5.00" in table and "mystery" in table


def test_a_coarse_or_bounded_mystery_gets_a_second_dish_and_a_known_solute_does_not():
    """Range-finding: the first dish's answer picks the second dish's solute; measured figures only."""
    args = E.parse_args(["--solutes", "mystery,nacl"])
    assert args.second_dish == "unknown" and args.dishes == 3

    def row(solute, measured=None, water=None, bound=None, dish=1, solute_g=6.0):
        return {
            "solute": solute,
            "dish": dish,
            "solute_g": solute_g,
            "measured_g_per_100g": measured,
            "water_g": water,
            "upper_bound_g_per_100g": bound,
        }

    # dissolved in 14.5 g: each 1 g increment is 7 % of the answer; again with what 28 g dissolves at 41.4
    assert E.next_dish(row("mystery", measured=41.4, water=14.5), args) == pytest.approx(11.59)
    # the dish filled below 10.4 g per 100 g: half of what 28 g would take at the bound (1.46 g), but no less than
    # the dish's scale can meter
    assert E.next_dish(row("mystery", bound=10.4), args) == pytest.approx(2.0)
    assert E.next_dish(row("mystery", measured=20.0, water=30.0), args) is None  # fine already
    assert E.next_dish(row("mystery", bound=10.4, dish=3), args) is None  # at most --dishes
    assert E.next_dish(row("nacl", measured=36.0, water=10.0), args) is None  # a handbook solute: its mass was chosen
    everything = E.parse_args(["--solutes", "nacl", "--second-dish", "all"])
    assert E.next_dish(row("nacl", measured=36.0, water=10.0), everything) == pytest.approx(10.08)
