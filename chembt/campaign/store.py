"""A campaign's results store: one run record per run, and results.csv over all of them.

    campaigns/<name>/
      campaign.json           the spec as run (name, timeout, faults, every run's key)
      runs/<run_id>/          the run record as ``chembt run`` writes it (summary.json, events.jsonl, plots)
      runs/<run_id>/result.json   the campaign's row for that run, written last: a run with it is finished
      runs/<run_id>.attempt1/ the first attempt of a run that crashed and was retried
      results.csv             one row per finished run (rewritten whole after each)

Resuming is reading the store: a run whose result.json exists is not run again; one that
was cut short (Ctrl-C, a crash of the driver, a machine lost) has none and is run again
from scratch. ``status`` counts done, failed and pending against the spec's runs.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

COLUMNS = (
    "experiment",
    "lab",
    "robot",
    "seed",
    "parameters",
    "fault",
    "outcome",
    "ok",
    "reason",
    "solubility_g_per_100g",
    "temperature_c",
    "literature_g_per_100g",
    "error_pct",
    "sim_time_s",
    "wall_time_s",
    "peak_rss_mib",
    "attempts",
    "exit_code",
    "record",
)
RESULT = "result.json"


@dataclass
class Status:
    done: list[str]
    failed: list[str]
    pending: list[str]
    unknown: list[str]  # finished runs in the store that the spec no longer asks for

    def line(self) -> str:
        total = len(self.done) + len(self.failed) + len(self.pending)
        return f"{len(self.done)} done, {len(self.failed)} failed, {len(self.pending)} pending of {total} runs"


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


class CampaignStore:
    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.runs_dir = self.root / "runs"

    def create(self, spec_json: dict) -> None:
        """Make the folders and write campaign.json (a resumed campaign's is replaced by the spec as run now)."""
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        _atomic_write(self.root / "campaign.json", json.dumps(spec_json, indent=1, ensure_ascii=False) + "\n")

    def spec_json(self) -> dict | None:
        path = self.root / "campaign.json"
        return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None

    def record_dir(self, run_id: str) -> Path:
        return self.runs_dir / run_id

    def result(self, run_id: str) -> dict | None:
        path = self.record_dir(run_id) / RESULT
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def results(self) -> list[dict]:
        """Every finished run's row, in run-id order."""
        if not self.runs_dir.is_dir():
            return []
        rows = []
        for d in sorted(self.runs_dir.iterdir()):
            if d.is_dir():
                row = self.result(d.name)
                if row is not None:
                    rows.append(row)
        return rows

    def finished(self, run_ids) -> set[str]:
        return {rid for rid in run_ids if (self.record_dir(rid) / RESULT).is_file()}

    def clear(self, run_id: str) -> None:
        """Remove what a cut-short run left (it is run again from scratch)."""
        shutil.rmtree(self.record_dir(run_id), ignore_errors=True)

    def keep_attempt(self, run_id: str, attempt: int, files: dict[str, bytes]) -> None:
        """The record of an attempt that crashed, beside the run's own (for the post-mortem)."""
        self._write_files(self.runs_dir / f"{run_id}.attempt{attempt}", files)

    def save(self, run_id: str, row: dict, files: dict[str, bytes]) -> None:
        """The run's record files, then its row (result.json last: the run counts as finished only then)."""
        d = self.record_dir(run_id)
        if d.exists():
            shutil.rmtree(d)
        self._write_files(d, files)
        _atomic_write(d / RESULT, json.dumps(row, indent=1, ensure_ascii=False, default=str) + "\n")
        self.write_csv()

    @staticmethod
    def _write_files(d: Path, files: dict[str, bytes]) -> None:
        d.mkdir(parents=True, exist_ok=True)
        for rel, data in files.items():
            target = (d / rel).resolve()
            if d.resolve() not in target.parents:
                continue  # a name that would leave the folder is not written
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)

    def write_csv(self) -> Path:
        path = self.root / "results.csv"
        _atomic_write(path, to_csv(self.results()))
        return path

    def status(self, run_ids: list[str]) -> Status:
        done: list[str] = []
        failed: list[str] = []
        pending: list[str] = []
        for rid in run_ids:
            row = self.result(rid)
            (pending if row is None else done if row.get("ok") else failed).append(rid)
        known = set(run_ids)
        unknown = [r.get("run_id") for r in self.results() if r.get("run_id") not in known]
        return Status(done, failed, pending, unknown)


def to_csv(rows: list[dict]) -> str:
    """results.csv: COLUMNS first, then any other scalar fields the rows have; parameters and fault as JSON."""
    extra = sorted({k for row in rows for k, v in row.items() if k not in COLUMNS and not isinstance(v, (dict, list))})
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=[*COLUMNS, *extra], extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        flat = dict(row)
        for key in ("parameters", "fault"):
            value = flat.get(key)
            flat[key] = "" if value in (None, {}) else json.dumps(value, sort_keys=True, ensure_ascii=False)
        writer.writerow({k: ("" if v is None else v) for k, v in flat.items()})
    return out.getvalue()


def read_csv(path: str | Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))
