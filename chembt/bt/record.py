"""Run records: what happened, kept so that a crash loses nothing before it.

A record directory holds
- ``events.jsonl``: one JSON object a line, each with ``t`` (the run clock) and ``kind``:
  ``status`` (a node's status changed), device commands and readings (from the backend's
  event sink), ``progress`` (a skill's progress bar: ``done``, ``total``, ``unit``),
  ``turbidity`` (``value``, optionally ``water_added_g``), ``result``, ``fault``, ...;
  every line is flushed as it is written;
- ``summary.json``: ``experiment``, ``outcome`` (done|aborted), ``reason``, ``results``,
  ``sim_time_s``, ``wall_time_s``;
- PNG plots: pour curves (the reading and the target against time, one line per pour)
  and turbidity against water added.

Plot conventions for skill authors: a pour sets ``self.progress = (reading_g, target_g,
"g")``; a turbidity observation records ``self.event("turbidity", value=...,
water_added_g=...)`` (without ``water_added_g`` the amount poured so far is used).
"""

from __future__ import annotations

import json
import math
import os
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from chembt.errors import InputError

OUTCOMES = ("done", "aborted")


def default_record_dir(root: str | Path = "runs") -> Path:
    """A fresh timestamped folder under ``root``."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    path = Path(root) / stamp
    n = 1
    while path.exists():
        n += 1
        path = Path(root) / f"{stamp}-{n}"
    return path


def jsonable(value):
    """Numbers, arrays and paths as plain JSON; NaN and infinities as null."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    if hasattr(value, "to_json"):
        return jsonable(value.to_json())
    return str(value)


def check_record_dir(directory: str | Path) -> Path:
    """A directory for one run's record: new, or without a record in it (two runs' events must never mix)."""

    path = Path(directory)
    if path.exists() and not path.is_dir():
        raise InputError(f"--record {path}: not a directory")
    if (path / "events.jsonl").exists():
        raise InputError(
            f"--record {path}: it already holds a run's record (events.jsonl); give a new directory or remove it"
        )
    return path


class RunRecord:
    """Writes a run's events as they happen, then its summary and plots; one run per directory."""

    def __init__(self, directory: str | Path | None, clock=None):
        self.directory = Path(directory) if directory is not None else None
        self.clock = clock  # anything with now(); set by the executive
        self._file = None
        self.counts: dict[str, int] = {}
        self.progress: list[dict] = []  # progress events of pours (for the plots)
        self.turbidity: list[dict] = []
        self.listeners: list = []  # callables given each event as written (a live 3-D view: chembt.view)
        self._wall_start = time.monotonic()
        if self.directory is not None:
            check_record_dir(self.directory)
            self.directory.mkdir(parents=True, exist_ok=True)
            self._file = open(self.directory / "events.jsonl", "x", encoding="utf-8", buffering=1)

    def now(self) -> float:
        return self.clock.now() if self.clock is not None else 0.0

    def event(self, kind: str, **fields) -> None:
        """Append one event stamped with the run clock, flushed at once."""
        entry = {"t": round(self.now(), 6), "kind": kind, **fields}
        self.counts[kind] = self.counts.get(kind, 0) + 1
        if kind == "progress" and fields.get("skill") == "pour":
            self.progress.append(entry)
        elif kind == "turbidity":
            self.turbidity.append(entry)
        if self._file is not None:
            self._file.write(json.dumps(jsonable(entry), ensure_ascii=False) + "\n")
            self._file.flush()
        for listener in self.listeners:
            listener(entry)

    def write_tree(self, root) -> None:
        """The tree's shape as a ``tree`` event (each node's id, name, type and parent), so that a
        report or a replay can hang the ``status`` events (which name a node by id) on it."""
        self.event("tree", nodes=tree_nodes(root))

    def device_sink(self, data: dict) -> None:
        """The backend's event sink: a device command or reading, as the device reported it."""
        data = dict(data)
        kind = data.pop("kind", "device")
        self.event(kind, **data)

    def wall_time_s(self) -> float:
        return time.monotonic() - self._wall_start

    def write_summary(
        self, experiment: str, outcome: str, reason: str, results: dict, sim_time_s: float, wall_time_s: float, **extra
    ) -> dict:
        if outcome not in OUTCOMES:
            raise ValueError(f"outcome must be one of {OUTCOMES}")
        summary = {
            "experiment": experiment,
            "outcome": outcome,
            "reason": reason,
            "results": jsonable(results),
            "sim_time_s": round(float(sim_time_s), 3),
            "wall_time_s": round(float(wall_time_s), 3),
            **jsonable(extra),
        }
        if self.directory is not None:
            tmp = self.directory / "summary.json.tmp"
            tmp.write_text(json.dumps(summary, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
            os.replace(tmp, self.directory / "summary.json")
        return summary

    def add_to_summary(self, key: str, value) -> None:
        """Add ``key`` to a written summary.json (the simulator's truth goes in after the run, apart from results)."""
        if self.directory is None or not (self.directory / "summary.json").exists():
            return
        summary = json.loads((self.directory / "summary.json").read_text(encoding="utf-8"))
        summary[key] = jsonable(value)
        tmp = self.directory / "summary.json.tmp"
        tmp.write_text(json.dumps(summary, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
        os.replace(tmp, self.directory / "summary.json")

    def write_plots(self) -> list[Path]:
        """The PNG plots for what this run did (none when it poured and observed nothing)."""
        if self.directory is None:
            return []
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        written = []
        pours = _by_node(self.progress)
        if pours:
            fig, ax = plt.subplots(figsize=(7, 4))
            for i, (node, points) in enumerate(pours.items()):
                t = [p["t"] for p in points]
                line = ax.plot(t, [p["done"] for p in points], label=f"{node} reading")[0]
                ax.plot(
                    t,
                    [p["total"] for p in points],
                    "--",
                    color=line.get_color(),
                    label=f"{node} target" if i < 6 else None,
                )
            ax.set_xlabel("run time (s)")
            ax.set_ylabel(f"poured ({pours[next(iter(pours))][0].get('unit', 'g')})")
            ax.set_title("Pours: reading and target")
            if len(pours) <= 6:
                ax.legend(fontsize="small")
            fig.tight_layout()
            path = self.directory / "pour_curves.png"
            fig.savefig(path, dpi=100)
            plt.close(fig)
            written.append(path)
        if self.turbidity:
            water = self.water_added_at([e["t"] for e in self.turbidity])
            xs = [
                e.get("water_added_g", w) if e.get("water_added_g") is not None else w
                for e, w in zip(self.turbidity, water)
            ]
            fig, ax = plt.subplots(figsize=(6, 4))
            ax.plot(xs, [e["value"] for e in self.turbidity], "o-")
            ax.set_xlabel("water added (g)")
            ax.set_ylabel("turbidity (mean V)")
            ax.set_title("Turbidity against water added")
            fig.tight_layout()
            path = self.directory / "turbidity.png"
            fig.savefig(path, dpi=100)
            plt.close(fig)
            written.append(path)
        return written

    def water_added_at(self, times: list[float]) -> list[float]:
        """What the pours had delivered by each time (their last readings before it)."""
        out = []
        for t in times:
            total = 0.0
            for points in _by_node(self.progress).values():
                before = [p for p in points if p["t"] <= t]
                if before:
                    total += float(before[-1]["done"])
            out.append(total)
        return out

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _by_node(events: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for e in events:
        out.setdefault(f"{e.get('node', '?')}#{e.get('run', 0)}", []).append(e)
    return out


def node_id(node) -> str:
    """A node's id as the record writes it (the first 8 hex digits of its uuid)."""
    return str(node.id)[:8]


def tree_nodes(root) -> list[dict]:
    """Every node of ``root``'s tree once, parents before children: id, name, type, parent id, skill,
    and ``until`` for a loop's condition (whose FAILURE means "not yet", not a fault)."""
    out = []
    conditions = {id(n.until) for n in root.iterate() if getattr(n, "until", None) is not None}

    def visit(node, parent) -> None:
        manifest = getattr(node, "manifest", None)
        out.append(
            {
                "id": node_id(node),
                "name": node.name,
                "type": type(node).__name__,
                "parent": parent,
                "skill": getattr(manifest, "name", None),
                "until": id(node) in conditions,
            }
        )
        for child in node.children:
            visit(child, node_id(node))

    visit(root, None)
    return out


def read_events(directory: str | Path) -> list[dict]:
    """Every event of a record, in order (for tests and evaluation tools)."""
    with open(Path(directory) / "events.jsonl", encoding="utf-8") as fh:
        return [json.loads(line) for line in fh if line.strip()]
