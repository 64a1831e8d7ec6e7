"""The van 't Hoff fit of solubility points, with its uncertainty, and the campaign's plots and counts."""

import math

import numpy as np
import pytest
from rich.console import Console

from chembt.campaign.fit import (
    Point,
    fit_rows,
    fit_van_t_hoff,
    from_mole_fraction,
    mole_fraction,
    points_from_rows,
)
from chembt.campaign.report import fault_counts, write_report
from chembt.campaign.spec import CampaignSpec
from chembt.chemistry import solubility_g_per_100g

TEMPS = (25.0, 40.0, 55.0, 70.0)


@pytest.mark.parametrize("solute", ["kno3", "alum", "nacl"])
def test_mole_fraction_round_trip(solute):
    for s in (5.0, 36.0, 120.0):
        assert from_mole_fraction(solute, mole_fraction(solute, s)) == pytest.approx(s, rel=1e-9)
    # alum on the handled basis: 11.63 g hydrate per 100 g free water is 6.01 g anhydrous per 100 g total water
    if solute == "alum":
        x = mole_fraction("alum", 11.63)
        n = 6.01 / 258.21
        assert x == pytest.approx(n / (n + 100 / 18.015), rel=2e-3)


def test_the_line_through_the_literature_and_its_uncertainty():
    rng = np.random.default_rng(0)
    points = [
        Point(
            t, solubility_g_per_100g("kno3", t) * (1 + rng.normal(0, 0.01)), 0.01 * solubility_g_per_100g("kno3", t), 3
        )
        for t in TEMPS
    ]
    fit = fit_van_t_hoff("potassium nitrate", points)
    assert fit.solute == "kno3"
    s, lo, hi = fit.curve(np.array(TEMPS))
    for t, value in zip(TEMPS, s):  # KNO3's curve is close to van 't Hoff over 25-70 °C
        assert value == pytest.approx(solubility_g_per_100g("kno3", t), rel=0.06)
    assert np.all(lo < s) and np.all(s < hi)
    # endothermic; the apparent enthalpy of the saturated curve in mole fractions (about 21 kJ/mol) is below the
    # 35 kJ/mol of dissolving at infinite dilution, as for every salt this concentrated
    assert 15.0 < fit.enthalpy_kj_per_mol < 35.0
    assert fit.enthalpy_sd_kj_per_mol > 0
    # more scatter, wider band
    noisy = [
        Point(p.temperature_c, p.solubility_g_per_100g * f, p.std_g_per_100g, 3)
        for p, f in zip(points, (1.1, 0.9, 1.1, 0.9))
    ]
    assert fit_van_t_hoff("kno3", noisy).enthalpy_sd_kj_per_mol > fit.enthalpy_sd_kj_per_mol


def test_two_points_fit_without_uncertainty_and_one_is_refused():
    two = [Point(25.0, 38.0, 0.0, 1), Point(55.0, 96.0, 0.0, 1)]
    fit = fit_van_t_hoff("kno3", two)
    assert fit.cov is None and fit.enthalpy_sd_kj_per_mol is None
    s, _, _ = fit.curve([25.0, 55.0])
    assert s == pytest.approx([38.0, 96.0], rel=1e-9)
    with pytest.raises(ValueError, match="two temperatures"):
        fit_van_t_hoff("kno3", two[:1])


def rows_for(solute, seeds=(0, 1, 2)):
    rows = []
    for t in TEMPS:
        for seed in seeds:
            truth = solubility_g_per_100g(solute, t)
            rows.append(
                {
                    "run_id": f"{solute}{t}{seed}",
                    "cell": f"{solute} T={t}",
                    "experiment": f"{solute}.xdl",
                    "parameters": {"temperature": f"{t} °C"},
                    "seed": seed,
                    "solute": solute,
                    "ok": True,
                    "outcome": "done",
                    "solubility_g_per_100g": truth * (1 + 0.005 * (seed - 1)),
                    "temperature_c": t,
                    "truth_g_per_100g": truth,
                    "truth_error_pct": 0.5 * abs(seed - 1),
                    "wall_time_s": 60.0,
                    "peak_rss_mib": 400.0,
                }
            )
    return rows


def test_points_average_the_seeds_of_each_cell():
    points = points_from_rows(rows_for("alum"))["alum"]
    assert [p.n for p in points] == [3, 3, 3, 3]
    assert [p.temperature_c for p in points] == list(TEMPS)
    for p in points:
        assert p.solubility_g_per_100g == pytest.approx(p.truth_g_per_100g, rel=1e-9)
        assert p.std_g_per_100g == pytest.approx(0.005 * p.truth_g_per_100g, rel=1e-6)
        assert p.error_pct == pytest.approx(0.0, abs=1e-9)


def test_report_writes_the_plots_the_fit_and_the_fault_counts(tmp_path):
    (tmp_path / "runs").mkdir()
    rows = rows_for("kno3") + rows_for("alum")
    rows.append(
        {
            "run_id": "f1",
            "cell": "faulted",
            "ok": True,
            "outcome": "aborted",
            "fault": {"kind": "mute"},
            "fault_hit": True,
            "safe_stop": True,
            "record_complete": True,
            "fault_named": True,
        }
    )
    spec = CampaignSpec("t", tmp_path / "t.yaml", [])
    with open(tmp_path / "console.txt", "w") as stream:
        out = write_report(tmp_path, rows, spec, Console(file=stream, width=200))
    assert set(out["plots"]) == {"solubility_vs_temperature.png", "error_histogram.png", "success_per_cell.png"}
    for name in out["plots"]:
        assert (tmp_path / name).stat().st_size > 10_000
    assert set(out["fits"]) == {"kno3", "alum"}
    assert out["fits"]["alum"]["points"][0]["n"] == 3
    assert out["faults"] == {
        "injected": 1,
        "hit": 1,
        "aborted": 1,
        "safe_stops": 1,
        "records_complete": 1,
        "named_in_summary": 1,
        "not_hit_and_done": 0,
        "by_kind": {"mute": 1},
    }
    assert (tmp_path / "fit.json").is_file() and (tmp_path / "summary.json").is_file()
    text = (tmp_path / "console.txt").read_text()
    assert "van 't Hoff kno3" in text and "faults: 1 injected" in text


def test_fault_counts_none_without_faults():
    assert fault_counts(rows_for("kno3")) is None
    assert math.isfinite(fit_rows(rows_for("kno3"))["kno3"].b)
