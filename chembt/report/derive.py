"""What a report shows, derived from a run record's files (summary.json, events.jsonl).

Everything here reads the record only: a report can be written again from a record copied
off the machine that ran it. The tree is the record's last ``tree`` event; a record from before the ``tree`` event (chembt.bt.record)
still gets a tree: the nodes its status events name, flat under the run.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from chembt.bt.record import RunRecord
from chembt.errors import Diagnostic, InputError, Location

FAULT_KINDS = ("fault", "retry", "retry_exhausted", "plot_failed", "plugin_problem", "limit")


@dataclass
class NodeStats:
    """One node's story: final status, time spent running (run clock), how often it started."""

    id: str
    name: str
    type: str = ""
    parent: str | None = None
    skill: str | None = None
    until: bool = False  # a loop's condition: its FAILURE means "not yet"
    status: str = "INVALID"
    message: str = ""
    attempts: int = 0
    time_s: float = 0.0
    first_t: float | None = None
    last_t: float | None = None
    children: list[str] = field(default_factory=list)


@dataclass
class Interval:
    """A skill (or step) running from ``start`` to ``end``, and how it ended."""

    node: str
    id: str
    skill: str | None
    start: float
    end: float
    outcome: str


@dataclass
class Run:
    """A record read back: its summary, its events and what follows from them."""

    directory: Path
    summary: dict
    events: list[dict]
    warnings: list[str] = field(default_factory=list)

    def of(self, kind: str) -> list[dict]:
        return [e for e in self.events if e.get("kind") == kind]

    def first(self, kind: str) -> dict | None:
        return next((e for e in self.events if e.get("kind") == kind), None)

    def last(self, kind: str) -> dict | None:
        return next((e for e in reversed(self.events) if e.get("kind") == kind), None)

    @property
    def tree(self) -> dict | None:
        """The tree's last shape (a plan node adds the steps it planned while the run goes on)."""
        return self.last("tree")

    @property
    def end_t(self) -> float:
        end = self.first("run_end")
        if end is not None:
            return float(end["t"])
        return max((float(e.get("t", 0.0)) for e in self.events), default=float(self.summary.get("sim_time_s") or 0.0))

    @property
    def start_t(self) -> float:
        start = self.first("run_start")
        return float(start["t"]) if start is not None else 0.0


def is_run_dir(path: Path) -> bool:
    return (path / "summary.json").is_file() or (path / "events.jsonl").is_file()


def load_run(directory: str | Path) -> Run:
    """A run record's summary and events (InputError naming the file and line when they are not a record)."""
    path = Path(directory)
    if not path.is_dir():
        raise InputError(Diagnostic(Location(str(path)), "no such run record directory"))
    events_path, summary_path = path / "events.jsonl", path / "summary.json"
    if not events_path.is_file():
        raise InputError(Diagnostic(Location(str(path)), "not a run record: no events.jsonl"))
    warnings = []
    summary: dict = {}
    if summary_path.is_file():
        try:
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise InputError(
                Diagnostic(Location(str(summary_path), exc.lineno, exc.colno), f"not JSON: {exc.msg}")
            ) from None
    else:
        warnings.append("no summary.json: the run did not finish (its events are shown up to where they stop)")
    events = []
    lines = events_path.read_text(encoding="utf-8").splitlines()
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            event = json.loads(line)
        except json.JSONDecodeError as exc:
            if n == len(lines):  # a run killed mid-write leaves half a last line
                warnings.append(f"{events_path}:{n}: the last line is cut off (ignored)")
                continue
            raise InputError(Diagnostic(Location(str(events_path), n, exc.colno), f"not JSON: {exc.msg}")) from None
        if not isinstance(event, dict) or "kind" not in event:
            raise InputError(Diagnostic(Location(str(events_path), n), "not a record event (an object with a 'kind')"))
        events.append(event)
    return Run(path, summary, events, warnings)


def node_stats(run: Run) -> tuple[list[str], dict[str, NodeStats]]:
    """(root ids, stats by node id): each node's final status, time spent and attempts."""
    stats: dict[str, NodeStats] = {}
    tree = run.tree
    roots: list[str] = []
    if tree is not None:
        for n in tree.get("nodes", []):
            stats[n["id"]] = NodeStats(
                n["id"], n.get("name", "?"), n.get("type", ""), n.get("parent"), n.get("skill"), bool(n.get("until"))
            )
            if n.get("parent") in stats:
                stats[n["parent"]].children.append(n["id"])
            else:
                roots.append(n["id"])
    running_since: dict[str, float] = {}
    for e in run.of("status"):
        key = e.get("id") or e.get("node")
        node = stats.get(key)
        if node is None:  # an older record: no tree event, the nodes as the statuses name them
            node = stats[key] = NodeStats(key, e.get("node", "?"), skill=e.get("skill"))
            roots.append(key)
        t = float(e.get("t", 0.0))
        status = e.get("status", "INVALID")
        node.skill = node.skill or e.get("skill")
        if e.get("message"):
            node.message = e["message"]
        if status == "RUNNING":
            node.attempts += 1
            running_since[key] = t
            node.first_t = t if node.first_t is None else node.first_t
        elif key in running_since:
            node.time_s += t - running_since.pop(key)
            node.last_t = t
        elif status in ("SUCCESS", "FAILURE"):  # started and finished within one tick
            node.attempts += 1
            node.first_t = t if node.first_t is None else node.first_t
            node.last_t = t
        node.status = status
    end = run.end_t
    for key, since in running_since.items():  # still running when the record stops
        stats[key].time_s += end - since
        stats[key].last_t = end
    return roots, stats


def intervals(run: Run, skills_only: bool = True) -> list[Interval]:
    """Each run of each skill (or of every node): when it started and ended, and how (a loop
    condition's FAILURE is "NOT_YET": the loop goes round again)."""
    tree = run.tree or {}
    conditions = {n["id"] for n in tree.get("nodes", []) if n.get("until")}
    out: list[Interval] = []
    open_: dict[str, tuple[float, dict]] = {}
    for e in run.of("status"):
        if skills_only and not e.get("skill"):
            continue
        key = e.get("id") or e.get("node")
        t = float(e.get("t", 0.0))
        if e.get("status") == "RUNNING":
            open_.setdefault(key, (t, e))
        elif key in open_ or e.get("status") in ("SUCCESS", "FAILURE"):  # (or done within one tick)
            start, first = open_.pop(key, (t, e))
            outcome = "NOT_YET" if e.get("status") == "FAILURE" and key in conditions else e.get("status", "?")
            out.append(Interval(first.get("node", "?"), key, first.get("skill"), start, t, outcome))
    for key, (start, first) in open_.items():
        out.append(Interval(first.get("node", "?"), key, first.get("skill"), start, run.end_t, "RUNNING"))
    return sorted(out, key=lambda i: i.start)


def steps(run: Run) -> list[NodeStats]:
    """The experiment's steps: the root's children (one per plan goal), with their outcomes."""
    roots, stats = node_stats(run)
    if run.tree is None or not roots:
        return []
    return [stats[c] for c in stats[roots[0]].children]


def pours(run: Run) -> dict[str, list[dict]]:
    """Each pour's progress events (reading and target against time), by node and run."""
    out: dict[str, list[dict]] = {}
    for e in run.of("progress"):
        if e.get("skill") == "pour":
            out.setdefault(f"{e.get('node', '?')}#{e.get('run', 0)}", []).append(e)
    return out


def turbidity_points(run: Run) -> list[tuple[float, float]]:
    """(water added g, turbidity) for each observation, water as the record's plots count it."""
    observed = run.of("turbidity")
    if not observed:
        return []
    counter = RunRecord(None)
    counter.progress = [e for points in pours(run).values() for e in points]
    poured = counter.water_added_at([float(e["t"]) for e in observed])
    return [
        (float(e["water_added_g"]) if e.get("water_added_g") is not None else w, float(e["value"]))
        for e, w in zip(observed, poured)
        if e.get("value") is not None
    ]


def temperatures(run: Run) -> dict[str, list[tuple[float, float]]]:
    """Temperature readings against the run clock, one series per device and quantity."""
    out: dict[str, list[tuple[float, float]]] = {}
    for e in run.of("reading"):
        quantity = str(e.get("quantity", ""))
        if "temperature" in quantity and e.get("value") is not None:
            out.setdefault(f"{e.get('device', '?')} {quantity.replace('_', ' ')}", []).append(
                (float(e["t"]), float(e["value"]))
            )
    for e in run.of("turbidity"):
        if e.get("temperature_c") is not None:
            out.setdefault("at each turbidity look", []).append((float(e["t"]), float(e["temperature_c"])))
    return out


def flat_results(results: dict, prefix: str = "") -> dict[str, object]:
    """Nested results as one level ("solubility.solute_g" and, where unambiguous, "solute_g")."""
    out: dict[str, object] = {}
    for key, value in results.items():
        if isinstance(value, dict):
            for k, v in flat_results(value, f"{prefix}{key}.").items():
                out[k] = v
                out.setdefault(k.rsplit(".", 1)[-1], v)
        else:
            out[f"{prefix}{key}"] = value
    return out


def truth_rows(summary: dict) -> list[tuple[str, object, object]]:
    """(quantity, measured, simulator's truth) for each number of the ``simulation`` block's ``truth``.

    A block without a ``truth`` part is compared whole (its seed and drawn parameters are not results).
    """
    block = summary.get("simulation")
    truth = block.get("truth", block) if isinstance(block, dict) else None
    if not isinstance(truth, dict):
        return []
    measured = flat_results(summary.get("results") or {})
    return [(key, measured.get(key), value) for key, value in flat_results(truth).items() if "." not in key]
