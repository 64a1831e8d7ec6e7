"""A campaign's summary: a table per grid cell, the solubility curves with their van 't Hoff fits,
the plots (solubility against temperature with the literature curve and error bars over seeds,
the error histogram, success per cell), the fault counts and the report page.

Written into the campaign's folder: summary.json, fit.json, solubility_vs_temperature.png,
error_histogram.png, success_per_cell.png and report.html (chembt.report's campaign page
over the run records, each run's page beside its record).
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from rich.console import Console
from rich.table import Table

from chembt.campaign.fit import fit_rows, points_from_rows
from chembt.chemistry import solubility_g_per_100g, substance
from chembt.errors import ChembtError
from chembt.report import write_report as write_report_page

POINT_TOLERANCE_PCT = 2.0


def _num(value) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def cells(rows: list[dict]) -> dict[str, list[dict]]:
    by_cell: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        by_cell[row.get("cell") or row.get("run_id", "?")].append(row)
    return dict(sorted(by_cell.items()))


def fault_counts(rows: list[dict]) -> dict | None:
    """Faults injected, hit, safe stops and complete records over the faulted runs (None: no faults)."""
    faulted = [r for r in rows if r.get("fault")]
    if not faulted:
        return None
    hit = [r for r in faulted if r.get("fault_hit")]
    return {
        "injected": len(faulted),
        "hit": len(hit),
        "aborted": sum(1 for r in hit if r.get("outcome") == "aborted"),
        "safe_stops": sum(1 for r in hit if r.get("safe_stop")),
        "records_complete": sum(1 for r in faulted if r.get("record_complete")),
        "named_in_summary": sum(1 for r in faulted if r.get("fault_named")),
        "not_hit_and_done": sum(1 for r in faulted if not r.get("fault_hit") and r.get("outcome") == "done"),
        "by_kind": {
            kind: sum(1 for r in hit if (r.get("fault") or {}).get("kind") == kind)
            for kind in sorted({(r.get("fault") or {}).get("kind") for r in faulted})
        },
    }


def summary_table(rows: list[dict]) -> Table:
    table = Table(title="campaign results per cell (over seeds)")
    table.add_column("cell", overflow="fold", ratio=1)
    for name in ("runs", "ok", "solubility", "T °C", "truth", "error %", "wall s", "peak MiB"):
        table.add_column(name, justify="right", no_wrap=True)
    for cell, sel in cells(rows).items():
        sol = [v for v in (_num(r.get("solubility_g_per_100g")) for r in sel) if v is not None]
        temps = [v for v in (_num(r.get("temperature_c")) for r in sel) if v is not None]
        truth = [v for v in (_num(r.get("truth_g_per_100g")) for r in sel) if v is not None]
        errs = [v for v in (_num(r.get("truth_error_pct")) for r in sel) if v is not None]
        walls = [v for v in (_num(r.get("wall_time_s")) for r in sel) if v is not None]
        rss = [v for v in (_num(r.get("peak_rss_mib")) for r in sel) if v is not None]
        sd = f" ± {np.std(sol, ddof=1):.2f}" if len(sol) > 1 else ""
        table.add_row(
            cell,
            str(len(sel)),
            str(sum(1 for r in sel if r.get("ok"))),
            f"{np.mean(sol):.2f}{sd}" if sol else "-",
            f"{np.mean(temps):.1f}" if temps else "-",
            f"{np.mean(truth):.2f}" if truth else "-",
            f"{max(errs):.2f}" if errs else "-",
            f"{np.median(walls):.0f}" if walls else "-",
            f"{max(rss):.0f}" if rss else "-",
        )
    return table


def plot_curves(rows: list[dict], fits: dict, path: Path) -> bool:
    """Solubility against temperature per solute: the points (mean ± sd over seeds), the literature and the fit."""
    points = points_from_rows(rows)
    if not points:
        return False
    fig = Figure(figsize=(5.2 * len(points), 4.2))
    axes = fig.subplots(1, len(points), squeeze=False)
    for ax, (solute, pts) in zip(axes[0], sorted(points.items())):
        temps = [p.temperature_c for p in pts]
        lo, hi = min(temps) - 3, max(temps) + 3
        table = substance(solute).solubility_table
        grid = np.linspace(max(lo, table[0][0]), min(hi, table[-1][0]), 100)
        ax.plot(
            grid,
            [solubility_g_per_100g(solute, t) for t in grid],
            color="#7f8c8d",
            label="literature (chembt.chemistry)",
        )
        if solute in fits:
            fit = fits[solute]
            s, s_lo, s_hi = fit.curve(grid)
            ax.plot(grid, s, color="#2471a3", linestyle="--", label="van 't Hoff fit")
            ax.fill_between(grid, s_lo, s_hi, color="#2471a3", alpha=0.2, label="fit ± 1 sd")
        ax.errorbar(
            temps,
            [p.solubility_g_per_100g for p in pts],
            yerr=[p.std_g_per_100g for p in pts],
            fmt="o",
            color="#c0392b",
            capsize=4,
            label="measured (mean ± sd over seeds)",
        )
        ax.set_xlabel("temperature (°C)")
        ax.set_ylabel("g per 100 g water")
        ax.set_title(solute)
        ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return True


def plot_errors(rows: list[dict], path: Path) -> bool:
    errs = [v for v in (_num(r.get("truth_error_pct")) for r in rows) if v is not None]
    if not errs:
        errs = [v for v in (_num(r.get("error_pct")) for r in rows) if v is not None]
    if not errs:
        return False
    fig = Figure(figsize=(5.5, 3.6))
    ax = fig.subplots()
    ax.hist(errs, bins=min(20, max(5, len(errs))), color="#2471a3")
    ax.axvline(POINT_TOLERANCE_PCT, color="#c0392b", linestyle="--", label=f"{POINT_TOLERANCE_PCT:g} %")
    ax.set_xlabel("|measured - simulator's truth| (%)")
    ax.set_ylabel("runs")
    ax.set_title(f"Solubility error, {len(errs)} runs")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return True


def plot_success(rows: list[dict], path: Path) -> bool:
    by_cell = cells(rows)
    if not by_cell:
        return False
    names = list(by_cell)
    rates = [sum(1 for r in by_cell[c] if r.get("ok")) / len(by_cell[c]) for c in names]
    fig = Figure(figsize=(7.5, 0.35 * len(names) + 1.5))
    ax = fig.subplots()
    ax.barh(range(len(names)), rates, color=["#3a9d5d" if r == 1 else "#e67e22" if r > 0 else "#c0392b" for r in rates])
    ax.set_yticks(range(len(names)), [f"{n} ({len(by_cell[n])})" for n in names], fontsize="x-small")
    ax.set_xlim(0, 1)
    ax.invert_yaxis()
    ax.set_xlabel("success (runs ok / runs)")
    ax.set_title("Success per cell of the grid")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return True


def write_report(root: Path, rows: list[dict], spec, console: Console) -> dict:
    """Print the table, the fits and the fault counts; write the plots, fit.json, summary.json, report.html."""
    root = Path(root)
    console.print(summary_table(rows))
    fits = fit_rows(rows)
    out = {
        "name": spec.name,
        "runs": len(rows),
        "ok": sum(1 for r in rows if r.get("ok")),
        "plots": [],
        "fits": {k: v.as_json() for k, v in fits.items()},
        "faults": fault_counts(rows),
    }
    for solute, fit in fits.items():
        judged = [p for p in fit.points if p.error_pct is not None]
        within = sum(1 for p in judged if p.error_pct <= POINT_TOLERANCE_PCT)
        out["fits"][solute]["points_within_tolerance"] = f"{within} of {len(judged)} within {POINT_TOLERANCE_PCT:g} %"
        sd = fit.enthalpy_sd_kj_per_mol
        console.print(
            f"van 't Hoff {solute}: ln x = {fit.a:.3f} + ({fit.b:.0f} K)/T, dH_sol = {fit.enthalpy_kj_per_mol:.1f}"
            + (f" ± {sd:.1f}" if sd is not None else "")
            + " kJ/mol"
        )
        for p in fit.points:
            err = "-" if p.error_pct is None else f"{p.error_pct:.2f} %"
            s, lo, hi = fit.curve([p.temperature_c])
            console.print(
                f"  {p.temperature_c:5.1f} °C: {p.solubility_g_per_100g:7.2f} ± {p.std_g_per_100g:.2f} (n={p.n}); "
                f"truth {p.truth_g_per_100g if p.truth_g_per_100g is None else round(p.truth_g_per_100g, 2)}, "
                f"error {err}; fit {s[0]:.2f} [{lo[0]:.2f}, {hi[0]:.2f}]"
            )
        console.print(f"  {solute}: {out['fits'][solute]['points_within_tolerance']} of the simulator's truth")
    if out["faults"]:
        f = out["faults"]
        console.print(
            f"faults: {f['injected']} injected, {f['hit']} hit the run, {f['aborted']} aborted, "
            f"{f['safe_stops']} safe stops (emulator: heater and stirrer off; arm stopped), "
            f"{f['records_complete']} records complete, {f['named_in_summary']} named in summary.json"
        )
    for name, plot in (
        ("solubility_vs_temperature.png", lambda p: plot_curves(rows, fits, p)),
        ("error_histogram.png", lambda p: plot_errors(rows, p)),
        ("success_per_cell.png", lambda p: plot_success(rows, p)),
    ):
        if plot(root / name):
            out["plots"].append(name)
    (root / "fit.json").write_text(json.dumps(out["fits"], indent=1) + "\n", encoding="utf-8")
    try:
        out["report"] = str(write_report_page(root / "runs", out=root / "report.html"))
    except (ChembtError, OSError, ValueError, KeyError) as exc:  # a page that cannot be drawn loses no results
        console.print(f"[yellow]report page not written: {exc}[/]")
    (root / "summary.json").write_text(json.dumps(out, indent=1, default=str) + "\n", encoding="utf-8")
    console.print(f"plots: {', '.join(str(root / p) for p in out['plots']) or 'none'}")
    return out
