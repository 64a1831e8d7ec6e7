"""``run_campaign``: the spec's missing runs on the engine, each result saved as it comes, then the report.

A run's row is made from what its task sent back: the summary's outcome, reason and
results, the simulator's truth where the record says what it was (the solubility at
the dish's true temperature: the probe's reading less its drawn offset), the check that
its record is complete and, for a faulted run, that it stopped safely.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from chembt.campaign.engine import Engine, Job, JobResult
from chembt.campaign.report import write_report
from chembt.campaign.runs import execute_run, run_payload
from chembt.campaign.spec import CampaignSpec, Fault, RunSpec
from chembt.campaign.store import CampaignStore, Status
from chembt.chemistry import canonical_name
from chembt.errors import Diagnostic, InputError, Location

TIMEOUT_MARGIN_S = 60.0  # the engine's own limit, past the run's (which the task enforces itself)


@dataclass
class CampaignOutcome:
    store: CampaignStore
    status: Status
    rows: list[dict]
    ran: int = 0
    wall_s: float = 0.0
    startup_s: float | None = None
    report: dict = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return 1 if self.status.failed or self.status.pending else 0


def default_out(spec: CampaignSpec) -> Path:
    return Path("campaigns") / spec.name


def record_complete(files: dict[str, bytes]) -> tuple[bool, str]:
    """A complete record: summary.json with an outcome, and every line of events.jsonl JSON."""
    if "summary.json" not in files:
        return False, "no summary.json"
    try:
        summary = json.loads(files["summary.json"])
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        return False, f"summary.json does not parse: {exc}"
    if not summary.get("outcome"):
        return False, "summary.json has no outcome"
    if "events.jsonl" not in files:
        return False, "no events.jsonl"
    for n, line in enumerate(files["events.jsonl"].decode("utf-8", "replace").splitlines(), 1):
        if line.strip():
            try:
                json.loads(line)
            except json.JSONDecodeError:
                return False, f"events.jsonl line {n} does not parse"
    return True, ""


def make_row(run: RunSpec, run_id: str, result: JobResult) -> tuple[dict, dict[str, bytes]]:
    """The run's row for results.csv and the record files to store."""
    row = {
        "run_id": run_id,
        **run.key,
        "cell": run.cell,
        "record": f"runs/{run_id}",
        "attempts": result.attempts,
        "first_failure": result.first_error,
    }
    if not result.ok:
        row.update(outcome="failed", ok=False, reason=result.error, wall_time_s=round(result.wall_s, 2))
        return row, {}
    value = result.value
    files = value.pop("files")
    summary = value.get("summary") or {}
    results = summary.get("results") or {}
    solubility = results.get("solubility") or {}
    outcome = (
        "timed out"
        if value["timed_out"]
        else summary.get("outcome") or {2: "bad input"}.get(value["exit_code"], "failed")
    )
    reason = summary.get("reason") or ((value.get("stderr_tail") or "").strip().splitlines() or [""])[-1][:300]
    if value["timed_out"]:
        reason = f"timed out: past the campaign's wall-clock limit; {reason}".rstrip("; ")
    complete, why = record_complete(files)
    row.update(
        outcome=outcome,
        reason=reason,
        exit_code=value["exit_code"],
        record_complete=complete,
        record_problem=why or None,
        sim_time_s=summary.get("sim_time_s"),
        wall_time_s=summary.get("wall_time_s") or value["wall_time_s"],
        peak_rss_mib=value["peak_rss_mib"],
        host=value.get("host"),
    )
    for key in ("solubility_g_per_100g", "temperature_c", "literature_g_per_100g", "error_pct"):
        row[key] = results.get(key, solubility.get(key))
    if solubility.get("solute"):
        row["solute"] = canonical_name(solubility["solute"])
        row["solute_g"], row["water_g"] = solubility.get("solute_g"), solubility.get("water_g")
        truth = ((summary.get("simulation") or {}).get("truth") or {}).get("solubility_g_per_100g")
        if truth is not None and row.get("solubility_g_per_100g") is not None:
            row["truth_g_per_100g"] = round(truth, 4)
            row["truth_error_pct"] = round(100.0 * abs(row["solubility_g_per_100g"] - truth) / truth, 3)
    fault = summary.get("fault")
    if run.fault:
        row["fault_hit"] = bool(fault and fault.get("hit"))
        row["safe_stop"] = bool(fault and fault.get("safe"))
        row["fault_named"] = bool(fault and fault.get("kind") == run.fault.kind)
        # a fault that hit must end the run aborted, safely, with a complete record naming it; one that never
        # hit (the devices were done before its time) leaves a run that must simply have finished
        row["ok"] = (
            complete
            and row["fault_named"]
            and (
                (row["fault_hit"] and outcome == "aborted" and row["safe_stop"])
                or (not row["fault_hit"] and outcome == "done")
            )
        )
        if fault:
            row["fault_state"] = fault.get("emulator")
    else:
        row["ok"] = outcome == "done" and complete
    return row, files


def _progress(console: Console) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("[green]{task.fields[ok]} ok[/] [red]{task.fields[failed]} failed[/]"),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    )


def run_campaign(
    spec: CampaignSpec,
    out: str | Path | None = None,
    workers: int | None = None,
    address: str | None = None,
    retry_failed: bool = False,
    task: Callable = execute_run,
    console: Console | None = None,
    report: bool = True,
) -> CampaignOutcome:
    """Run what the store at ``out`` lacks of ``spec`` (resumable), then write results.csv and the report."""
    console = console or Console(stderr=True)
    store = CampaignStore(out or default_out(spec))
    store.create(spec.as_json())
    by_id = {run.run_id: run for run in spec.runs}
    finished = store.finished(by_id)
    if retry_failed:
        finished = {rid for rid in finished if (store.result(rid) or {}).get("ok")}
    todo = [rid for rid in by_id if rid not in finished]
    for rid in todo:
        store.clear(rid)  # what a cut-short run left: it runs again from scratch
    console.print(
        f"campaign {spec.name}: {len(spec.runs)} runs, {len(finished)} already in {store.root}, {len(todo)} to run"
    )
    t0 = time.perf_counter()
    startup = None
    if todo:
        jobs = [
            Job(
                rid,
                task,
                (run_payload(by_id[rid]), spec.timeout_s),
                timeout_s=spec.timeout_s + TIMEOUT_MARGIN_S,
                fresh_process=False,
                label=f"chembt run {rid}",
            )
            for rid in todo
        ]
        ok = failed = 0
        with Engine(workers=workers, address=address) as engine, _progress(console) as progress:
            startup = engine.stats.startup_s
            bar = progress.add_task(spec.name, total=len(todo), ok=0, failed=0)
            for result in engine.run(jobs):
                row, files = make_row(by_id[result.key], result.key, result)
                if result.first_error and result.attempts > 1:
                    store.keep_attempt(result.key, 1, {"failure.txt": result.first_error.encode()})
                store.save(result.key, row, files)
                ok, failed = ok + bool(row["ok"]), failed + (not row["ok"])
                progress.update(bar, advance=1, ok=ok, failed=failed)
                mark = "[green]ok[/]" if row["ok"] else f"[red]{row['outcome']}[/]"
                progress.console.print(f"  {result.key}: {mark} {_result_text(row)}", highlight=False)
    store.write_csv()
    rows = store.results()
    status = store.status(list(by_id))
    outcome = CampaignOutcome(
        store, status, [r for r in rows if r.get("run_id") in by_id], len(todo), time.perf_counter() - t0, startup
    )
    if report:
        outcome.report = write_report(store.root, outcome.rows, spec, console)
    console.print(f"campaign {spec.name}: {status.line()}; results {store.root / 'results.csv'}")
    return outcome


def _result_text(row: dict) -> str:
    parts = []
    if row.get("solubility_g_per_100g") is not None:
        parts.append(f"{row['solubility_g_per_100g']:.2f} g/100 g at {row.get('temperature_c') or float('nan'):.1f} °C")
        if row.get("truth_error_pct") is not None:
            parts.append(f"{row['truth_error_pct']:.2f} % from the simulator's truth")
    if not row["ok"] or row.get("fault"):
        parts.append(str(row.get("reason") or "")[:160])
    if row.get("wall_time_s") is not None and not (
        isinstance(row["wall_time_s"], float) and math.isnan(row["wall_time_s"])
    ):
        parts.append(f"{float(row['wall_time_s']):.0f} s wall")
    return "; ".join(p for p in parts if p)


def print_status(root: str | Path, stream=None) -> int:
    """``chembt campaign status DIR``: done, failed and pending against the spec the store was run with."""
    stream = stream or sys.stdout
    store = CampaignStore(root)
    spec = store.spec_json()
    if spec is None:
        raise InputError(Diagnostic(Location(str(root)), "not a campaign folder (no campaign.json)"))
    ids = [_run_id(key) for key in spec["runs"]]
    status = store.status(ids)
    print(f"campaign {spec['name']} in {store.root}: {status.line()}", file=stream)
    for rid in status.failed:
        row = store.result(rid) or {}
        print(f"  failed  {rid}: {row.get('outcome')}: {str(row.get('reason') or '')[:160]}", file=stream)
    for rid in status.pending:
        print(f"  pending {rid}", file=stream)
    return 1 if status.failed or status.pending else 0


def _run_id(key: dict) -> str:
    """A stored key's run id (the same function of the key as RunSpec.run_id)."""
    fault = Fault(**key["fault"]) if key.get("fault") else None
    run = RunSpec(
        key["experiment"],
        Path(key["experiment"]),
        key["lab"],
        Path(key["lab"]),
        key["robot"],
        key["seed"],
        key.get("parameters") or {},
        fault,
    )
    return run.run_id
