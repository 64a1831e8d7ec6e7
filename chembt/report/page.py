"""report.html: one self-contained page per run record, and one per campaign (a folder of records).

Self-contained: the CSS, the script and the plots (matplotlib SVG, the timeline drawn as
SVG here) are inline, so the page opens from the file system, offline, and can be mailed.
"""

from __future__ import annotations

import html
import io
import math
import os
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from chembt.chemistry import solubility_g_per_100g, substance
from chembt.errors import Diagnostic, InputError, Location
from chembt.report.derive import (
    FAULT_KINDS,
    Run,
    flat_results,
    intervals,
    is_run_dir,
    load_run,
    node_stats,
    pours,
    steps,
    temperatures,
    truth_rows,
    turbidity_points,
)

REPORT_NAME = "report.html"
MARKS = {"SUCCESS": "✓", "FAILURE": "✗", "RUNNING": "▶", "INVALID": "·"}

CSS = """
body{font:14px/1.45 system-ui,-apple-system,Segoe UI,sans-serif;margin:0;color:#1d2430;background:#f6f7f9}
header{padding:18px 28px;background:#1d2430;color:#fff}
header h1{margin:0;font-size:20px} header p{margin:4px 0 0;color:#c8cfdb}
main{padding:8px 28px 40px;max-width:1200px}
section{background:#fff;border:1px solid #dde1e7;border-radius:6px;margin:16px 0;padding:12px 18px}
h2{font-size:16px;margin:4px 0 10px}
table{border-collapse:collapse} td,th{padding:3px 10px;border-bottom:1px solid #eceff3;text-align:left;vertical-align:top}
th{font-weight:600;color:#4a5464} td.num{text-align:right;font-variant-numeric:tabular-nums}
.badge{display:inline-block;white-space:nowrap;padding:1px 8px;border-radius:10px;font-weight:600;font-size:12px}
.SUCCESS,.done{background:#dcf3e3;color:#17652f} .FAILURE,.aborted{background:#fde0e0;color:#9b1c1c}
.RUNNING{background:#fff4d1;color:#7a5800} .INVALID{background:#eceff3;color:#6b7483}
ul.tree{list-style:none;padding-left:18px;margin:2px 0} ul.tree li{margin:1px 0}
ul.tree summary{cursor:pointer} .meta{color:#6b7483;font-size:12px} .msg{color:#4a5464;font-style:italic;font-size:12px}
.plots{display:flex;flex-wrap:wrap;gap:12px} .plots figure{margin:0} .plots svg{max-width:100%;height:auto}
.warn{background:#fff4d1;border:1px solid #e8d28a;padding:6px 10px;border-radius:4px}
.hl{outline:2px solid #e69500;background:#fff4d1}
#timeline svg{width:100%;height:auto} #timeline rect.bar{cursor:pointer}
button{font:inherit;font-size:12px;margin-right:6px}
"""

SCRIPT = """
(function(){
  function all(sel){return Array.prototype.slice.call(document.querySelectorAll(sel));}
  var expand=document.getElementById('expand'), collapse=document.getElementById('collapse');
  if(expand){expand.addEventListener('click',function(){all('#tree details').forEach(function(d){d.open=true;});});}
  if(collapse){collapse.addEventListener('click',function(){all('#tree details').forEach(function(d){d.open=false;});});}
  var filter=document.getElementById('filter');
  if(filter){filter.addEventListener('input',function(){
    var q=filter.value.toLowerCase();
    all('#tree li').forEach(function(li){li.style.display=(!q||li.textContent.toLowerCase().indexOf(q)>=0)?'':'none';});
  });}
  all('#timeline [data-node]').forEach(function(bar){bar.addEventListener('click',function(){
    var li=document.getElementById('node-'+bar.getAttribute('data-node'));
    if(!li){return;}
    for(var p=li.parentElement;p;p=p.parentElement){if(p.tagName==='DETAILS'){p.open=true;}}
    all('#tree .hl').forEach(function(x){x.classList.remove('hl');});
    li.classList.add('hl'); li.scrollIntoView({block:'center'});
  });});
  document.body.setAttribute('data-ready','1');
})();
"""


def esc(value) -> str:
    return html.escape(str(value), quote=True)


def fmt(value, digits: int = 2) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return f"{value:.{digits}f}" if isinstance(value, float) and math.isfinite(value) else str(value)
    if isinstance(value, list):
        return ", ".join(fmt(v, digits) for v in value)
    return str(value)


def page(title: str, subtitle: str, sections: list[str]) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta name="viewport" content="width=device-width,initial-scale=1"><title>{esc(title)}</title>'
        f"<style>{CSS}</style></head><body><header><h1>{esc(title)}</h1><p>{esc(subtitle)}</p></header><main>"
        + "".join(sections)
        + f"</main><script>{SCRIPT}</script></body></html>\n"
    )


def section(id_: str, title: str, body: str) -> str:
    return f'<section id="{id_}"><h2>{esc(title)}</h2>{body}</section>'


def svg_of(fig) -> str:
    """A matplotlib figure as inline SVG (no XML prologue), closed after."""
    buffer = io.StringIO()
    fig.savefig(buffer, format="svg", bbox_inches="tight", metadata={"Date": None})  # the same record, the same page
    plt.close(fig)
    text = buffer.getvalue()
    return text[text.index("<svg") :]


# -- one run -----------------------------------------------------------------------------
def outcome_section(run: Run) -> str:
    s = run.summary
    outcome = s.get("outcome", "unfinished")
    plan = run.first("plan") or {}
    rows = [
        ("outcome", f'<span class="badge {esc(outcome)}">{esc(outcome)}</span> {esc(s.get("reason", ""))}'),
        ("experiment", esc(s.get("experiment") or plan.get("experiment", "?"))),
        (
            "lab, robot, seed",
            esc(
                f"{plan.get('lab', '?')}, {plan.get('robot', '?')}, seed {plan.get('seed', '?')} ({plan.get('backend', '?')})"
            ),
        ),
        ("run clock", esc(f"{fmt(s.get('sim_time_s'), 1)} s ({fmt(s.get('wall_time_s'), 1)} s wall)")),
    ]
    faults = run.of("fault")
    if faults:
        rows.append(
            (
                "faults",
                "<br>".join(esc(f"t = {e['t']:.1f} s: {e.get('reason', '')} ({e.get('source', '?')})") for e in faults),
            )
        )
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    warnings = "".join(f'<p class="warn">{esc(w)}</p>' for w in run.warnings)
    return section("outcome", "Outcome", f"{warnings}<table>{body}</table>")


def reference_of(summary: dict, solubility: dict) -> tuple:
    """What a measured solubility is compared with, and the error against it (%).

    In simulation the sample's own truth (summary.json's ``simulation`` block, written after the
    run), since the simulated sample deviates from the handbook as a real batch would. On a real
    bench the handbook's curve (chembt/substances.yaml) at the temperature measured, where the
    substance has one: the page is read after the run, so the comparison cannot steer the search.
    Records written before the blind search carry their own literature figure, which is kept.
    """
    measured = solubility.get("solubility_g_per_100g")
    truth = ((summary.get("simulation") or {}).get("truth") or {}).get("solubility_g_per_100g")
    reference = truth or solubility.get("literature_g_per_100g") or handbook_of(solubility)
    if reference and isinstance(measured, (int, float)):
        return float(reference), 100.0 * (float(measured) - float(reference)) / float(reference)
    return reference, None


def handbook_of(solubility: dict) -> float | None:
    """The handbook's g per 100 g water for the result's solute and temperature, or None (no curve, out of range)."""
    solute, temperature = solubility.get("solute"), solubility.get("temperature_c")
    if not solute or not isinstance(temperature, (int, float)):
        return None
    try:
        if not substance(solute).has_curve:
            return None
        return solubility_g_per_100g(solute, float(temperature))
    except InputError:
        return None


def results_section(run: Run) -> str:
    results = run.summary.get("results") or {}
    rows = []
    solubility = results.get("solubility")
    if solubility:
        reference, error = reference_of(run.summary, solubility)
        rows.append(
            (
                "solubility (g per 100 g water)",
                solubility.get("solubility_g_per_100g"),
                reference,
                None if error is None else f"{error:+.2f} %",
            )
        )
        rows.append(("temperature (°C)", solubility.get("temperature_c"), None, None))
        rows.append(
            (
                f"solute {solubility.get('solute', '')} (g)",
                solubility.get("solute_g"),
                None,
                solubility.get("solute_source"),
            )
        )
        rows.append(
            (
                "water (g)",
                solubility.get("water_g"),
                None,
                "interval "
                + fmt(solubility.get("water_interval_g"))
                + (f"; {solubility['water_source']}" if solubility.get("water_source") else ""),
            )
        )
        rows.append(("water increments", solubility.get("increments"), None, None))
    shown = set(solubility or {})
    for key, value in flat_results({k: v for k, v in results.items() if k != "solubility" and k not in shown}).items():
        if key.count(".") <= 1:
            rows.append((key, value, None, None))
    head = "<tr><th>quantity</th><th>measured</th><th>reference (simulated truth, or the handbook)</th><th></th></tr>"
    body = "".join(
        f'<tr><td>{esc(k)}</td><td class="num">{esc(fmt(m, 3))}</td><td class="num">{esc(fmt(lit, 3))}</td>'
        f"<td>{esc(fmt(note)) if note is not None else ''}</td></tr>"
        for k, m, lit, note in rows
    )
    out = f"<table>{head}{body}</table>" if rows else "<p>No results recorded.</p>"
    truth = truth_rows(run.summary)
    if truth:
        trows = "".join(
            f'<tr><td>{esc(k)}</td><td class="num">{esc(fmt(m, 3))}</td><td class="num">{esc(fmt(t, 3))}</td>'
            f'<td class="num">{esc(_difference(m, t))}</td></tr>'
            for k, m, t in truth
        )
        out += (
            "<h2>Against the simulator's truth</h2><table><tr><th>quantity</th><th>measured</th><th>truth</th>"
            f"<th>difference</th></tr>{trows}</table>"
        )
    return section("results", "Results", out)


def _difference(measured, truth) -> str:
    if not isinstance(measured, (int, float)) or not isinstance(truth, (int, float)) or isinstance(measured, bool):
        return ""
    text = f"{measured - truth:+.3f}"
    return text + (f" ({100.0 * (measured - truth) / truth:+.2f} %)" if truth else "")


def steps_section(run: Run) -> str:
    found = steps(run)
    if not found:
        return section("steps", "Steps", "<p>The record has no tree (it predates the tree event).</p>")
    rows = "".join(
        f'<tr><td>{i}</td><td><span class="badge {s.status}">{MARKS.get(s.status, "?")} {s.status.lower()}</span></td>'
        f'<td>{esc(s.name)}</td><td class="num">{"" if s.first_t is None else f"{s.first_t:.1f}"}</td>'
        f'<td class="num">{s.time_s:.1f}</td></tr>'
        for i, s in enumerate(found, start=1)
    )
    return section(
        "steps",
        "Steps",
        f"<table><tr><th>#</th><th>outcome</th><th>step</th><th>started (s)</th><th>took (s)</th></tr>{rows}</table>",
    )


def tree_section(run: Run) -> str:
    roots, stats = node_stats(run)

    def item(key: str, depth: int) -> str:
        n = stats[key]
        attempts = f", {n.attempts} starts" if n.attempts > 1 else ""
        label = (
            f'<span class="badge {n.status}">{MARKS.get(n.status, "?")}</span> {esc(n.name)} '
            f'<span class="meta">{esc(n.skill or n.type)} · {n.time_s:.1f} s{attempts}</span>'
            + (f' <span class="msg">{esc(n.message)}</span>' if n.message else "")
        )
        if not n.children:
            return f'<li id="node-{esc(key)}">{label}</li>'
        open_ = " open" if depth < 1 or n.status in ("FAILURE", "RUNNING") else ""
        kids = "".join(item(c, depth + 1) for c in n.children)
        return f'<li id="node-{esc(key)}"><details{open_}><summary>{label}</summary><ul class="tree">{kids}</ul></details></li>'

    controls = (
        '<p><button id="expand" type="button">expand all</button><button id="collapse" type="button">collapse all</button>'
        '<input id="filter" placeholder="filter nodes" size="24"></p>'
    )
    body = "".join(item(r, 0) for r in roots)
    return section(
        "tree",
        "Behaviour tree: final status, time spent, starts",
        f'{controls}<ul class="tree" id="tree-root">{body}</ul>',
    )


LANE_H, LEFT, WIDTH = 18, 150, 1100
WORDS = {"NOT_YET": "condition not met yet"}  # a loop's condition failing: the loop goes round again
COLOURS = {"SUCCESS": "#3a9d5d", "FAILURE": "#c0392b", "INVALID": "#9aa3b1", "RUNNING": "#e69500", "NOT_YET": "#d9b84a"}


def timeline_svg(run: Run) -> str:
    """Which skill ran when (one lane per skill), the steps above, device commands and faults marked."""
    t0, t1 = min(run.start_t, 0.0), max(run.end_t, 1e-6)
    span = max(t1 - t0, 1e-6)

    def x(t: float) -> float:
        return LEFT + (WIDTH - LEFT - 10) * (float(t) - t0) / span

    runs = intervals(run)
    skills = list(dict.fromkeys(i.skill or "?" for i in runs))
    commands = [e for e in run.of("command")]
    devices = list(dict.fromkeys(e.get("device", "?") for e in commands))
    faults = [e for e in run.events if e.get("kind") in FAULT_KINDS]
    lanes = ["steps", *skills, *[f"{d} commands" for d in devices], "faults"]
    height = 30 + LANE_H * len(lanes)
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {WIDTH} {height}" role="img" aria-label="timeline">'
    ]
    for k, lane in enumerate(lanes):
        y = 6 + k * LANE_H
        parts.append(
            f'<text x="{LEFT - 6}" y="{y + 12}" text-anchor="end" font-size="11">{esc(lane)}</text>'
            f'<line x1="{LEFT}" x2="{WIDTH - 10}" y1="{y + LANE_H - 1}" y2="{y + LANE_H - 1}" stroke="#eceff3"/>'
        )
    for j, s in enumerate(steps(run)):
        if s.first_t is None:
            continue
        end = s.last_t if s.last_t is not None else t1
        parts.append(
            f'<rect class="bar" data-node="{esc(s.id)}" x="{x(s.first_t):.1f}" y="7" width="{max(1.0, x(end) - x(s.first_t)):.1f}" '
            f'height="{LANE_H - 4}" fill="{"#5b7db1" if j % 2 == 0 else "#8fa8cf"}"><title>{esc(s.name)}: '
            f"{s.first_t:.1f}-{end:.1f} s</title></rect>"
        )
    for i in runs:
        y = 7 + LANE_H * (1 + skills.index(i.skill or "?"))
        parts.append(
            f'<rect class="bar" data-node="{esc(i.id)}" x="{x(i.start):.1f}" y="{y}" width="{max(1.0, x(i.end) - x(i.start)):.1f}" '
            f'height="{LANE_H - 4}" fill="{COLOURS.get(i.outcome, "#777")}"><title>{esc(i.node)} ({WORDS.get(i.outcome, i.outcome.lower())}): '
            f"{i.start:.1f}-{i.end:.1f} s</title></rect>"
        )
    for e in commands:
        y = 7 + LANE_H * (1 + len(skills) + devices.index(e.get("device", "?")))
        parts.append(
            f'<line x1="{x(e["t"]):.1f}" x2="{x(e["t"]):.1f}" y1="{y}" y2="{y + LANE_H - 4}" stroke="#2d3e57" stroke-width="1">'
            f"<title>{esc(e.get('device', '?'))} {esc(e.get('command', ''))} at {e['t']:.1f} s</title></line>"
        )
    y = 7 + LANE_H * (len(lanes) - 1)
    for e in faults:
        cx = x(e["t"])
        parts.append(
            f'<path class="fault" d="M{cx:.1f} {y} l5 {LANE_H - 4} h-10 z" fill="#c0392b"><title>{esc(e["kind"])} at '
            f"{e['t']:.1f} s: {esc(e.get('reason', ''))}</title></path>"
        )
    for k in range(6):  # the time axis
        t = t0 + span * k / 5
        parts.append(f'<text x="{x(t):.1f}" y="{height - 4}" font-size="11" text-anchor="middle">{t:.0f} s</text>')
    parts.append("</svg>")
    return "".join(parts)


def plots(run: Run) -> list[tuple[str, str]]:
    """(caption, inline SVG) for the pour curves, turbidity against water, temperatures."""
    out = []
    poured = pours(run)
    if poured:
        fig, ax = plt.subplots(figsize=(7, 3.6))
        for i, (node, points) in enumerate(poured.items()):
            line = ax.plot(
                [p["t"] for p in points], [p["done"] for p in points], label=node.split("#")[0][:40] if i < 6 else None
            )[0]
            ax.plot([p["t"] for p in points], [p["total"] for p in points], "--", color=line.get_color(), linewidth=0.8)
        ax.set_xlabel("run time (s)")
        ax.set_ylabel(f"poured ({next(iter(poured.values()))[0].get('unit', 'g')})")
        ax.set_title("Pours: reading (solid) and target (dashed)")
        if len(poured) <= 6:
            ax.legend(fontsize="x-small")
        out.append(("pour curves", svg_of(fig)))
    looks = turbidity_points(run)
    if looks:
        fig, ax = plt.subplots(figsize=(5, 3.6))
        ax.plot([p[0] for p in looks], [p[1] for p in looks], "o-")
        ax.set_xlabel("water added (g)")
        ax.set_ylabel("turbidity (mean V)")
        ax.set_title("Turbidity against water added")
        out.append(("turbidity", svg_of(fig)))
    series = temperatures(run)
    if series:
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for name, values in series.items():
            ax.plot([v[0] for v in values], [v[1] for v in values], ".-", label=name)
        ax.set_xlabel("run time (s)")
        ax.set_ylabel("temperature (°C)")
        ax.set_title("Temperature")
        ax.legend(fontsize="x-small")
        out.append(("temperature", svg_of(fig)))
    return out


def render_run(run: Run) -> str:
    """The whole page of one run."""
    s = run.summary
    title = f"chembt run: {Path(str(s.get('experiment') or 'run')).name}"
    subtitle = f"{run.directory} · {s.get('outcome', 'unfinished')} · {fmt(s.get('sim_time_s'), 1)} s on the run clock"
    figures = "".join(
        f'<figure data-plot="{esc(c)}">{svg}<figcaption class="meta">{esc(c)}</figcaption></figure>'
        for c, svg in plots(run)
    )
    return page(
        title,
        subtitle,
        [
            outcome_section(run),
            results_section(run),
            steps_section(run),
            tree_section(run),
            section(
                "timeline",
                "Timeline",
                timeline_svg(run) + '<p class="meta">Bars: skills and steps (click one to find it in the tree; '
                "hover for times); ticks: device commands; triangles: faults and retries.</p>",
            ),
            section(
                "plots",
                "Plots",
                f'<div class="plots">{figures}</div>' if figures else "<p>Nothing poured or observed.</p>",
            ),
        ],
    )


# -- a campaign --------------------------------------------------------------------------
ATTEMPT = re.compile(r"\.attempt\d+$")


def run_dirs(directory: Path) -> list[Path]:
    """The run records directly under ``directory``, by name; a retried run's earlier attempts
    (``<run>.attemptN``, chembt.campaign.store) are left out: the run itself stands for them."""
    return sorted(p for p in directory.iterdir() if p.is_dir() and is_run_dir(p) and not ATTEMPT.search(p.name))


def render_campaign(directory: str | Path, runs: list[Run] | None = None, page_dir: str | Path | None = None) -> str:
    """One page over every run record in ``directory``: outcomes, results, errors, links to each run's
    page (relative to ``page_dir``, where the page will be: ``directory`` by default)."""
    directory = Path(directory)
    page_dir = Path(page_dir) if page_dir is not None else directory
    runs = runs if runs is not None else [load_run(p) for p in run_dirs(directory)]
    done = sum(1 for r in runs if r.summary.get("outcome") == "done")
    rows, errors, labels = [], [], []
    for r in runs:
        s = r.summary
        solubility = (s.get("results") or {}).get("solubility") or {}
        plan = r.first("plan") or {}
        link = os.path.relpath(r.directory / REPORT_NAME, page_dir)
        reference, error = reference_of(s, solubility)
        if error is not None:
            errors.append(float(error))
            labels.append(r.directory.name)
        rows.append(
            f'<tr><td><a href="{esc(link)}">{esc(r.directory.name)}</a></td><td>{esc(Path(str(s.get("experiment", "?"))).name)}</td>'
            f'<td>{esc(plan.get("robot", "?"))}</td><td class="num">{esc(plan.get("seed", "?"))}</td>'
            f'<td><span class="badge {esc(s.get("outcome", "INVALID"))}">{esc(s.get("outcome", "unfinished"))}</span></td>'
            f'<td class="num">{esc(fmt(solubility.get("solubility_g_per_100g")))}</td><td class="num">{esc(fmt(reference))}</td>'
            f'<td class="num">{esc(fmt(error))}</td><td class="num">{esc(fmt(s.get("sim_time_s"), 0))}</td>'
            f'<td class="num">{esc(fmt(s.get("wall_time_s"), 0))}</td><td>{esc(s.get("reason", ""))}</td></tr>'
        )
    head = (
        "<tr><th>run</th><th>experiment</th><th>robot</th><th>seed</th><th>outcome</th><th>solubility</th><th>reference</th>"
        "<th>error %</th><th>run clock (s)</th><th>wall (s)</th><th>reason</th></tr>"
    )
    summary = (
        f"<p>{done} of {len(runs)} runs done"
        + (
            f"; solubility error mean {sum(errors) / len(errors):+.2f} %, mean absolute {sum(abs(e) for e in errors) / len(errors):.2f} %, "
            f"worst {max(errors, key=abs):+.2f} %"
            if errors
            else ""
        )
        + ".</p>"
    )
    sections = [section("campaign", "Runs", summary + f"<table>{head}{''.join(rows)}</table>")]
    if errors:
        fig, ax = plt.subplots(figsize=(max(4, 0.5 * len(errors) + 2), 3.2))
        ax.bar(range(len(errors)), errors, color=["#3a9d5d" if abs(e) < 2 else "#c0392b" for e in errors])
        ax.set_xticks(range(len(errors)), labels, rotation=45, ha="right", fontsize="x-small")
        ax.axhline(0, color="#1d2430", linewidth=0.8)
        ax.set_ylabel("error against the reference (%)")
        ax.set_title("Solubility error per run")
        sections.append(
            section("plots", "Plots", f'<div class="plots"><figure data-plot="errors">{svg_of(fig)}</figure></div>')
        )
    return page(f"chembt campaign: {directory.name}", f"{directory} · {len(runs)} runs", sections)


def write_report(path: str | Path, out: str | Path | None = None) -> Path:
    """Write report.html for a run record, or for a campaign (a folder of run records: each run's page too)."""
    path = Path(path)
    if not path.is_dir():
        raise InputError(
            Diagnostic(Location(str(path)), "no such directory (give a run record or a folder of run records)")
        )
    if is_run_dir(path):
        target = Path(out) if out else path / REPORT_NAME
        _write(target, render_run(load_run(path)))
        return target
    dirs = run_dirs(path)
    if not dirs:
        raise InputError(
            Diagnostic(
                Location(str(path)), "neither a run record (summary.json, events.jsonl) nor a folder of run records"
            )
        )
    runs = [load_run(p) for p in dirs]
    for r in runs:
        _write(r.directory / REPORT_NAME, render_run(r))
    target = Path(out) if out else path / REPORT_NAME
    _write(target, render_campaign(path, runs, page_dir=target.parent))
    return target


def _write(target: Path, text: str) -> None:
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, target)


__all__ = ["REPORT_NAME", "load_run", "render_campaign", "render_run", "write_report"]
