"""A campaign's YAML: the grid of runs, its limits and its faults, checked in full before anything runs.

    name: salts
    runs:                      # the cartesian product of these lists
      experiments: [trees/solubility_nacl.xdl, trees/solubility_sucrose.xdl]
      labs: [trees/labs/paper_lab.yaml]
      robots: [panda8]
      seeds: [0, 1, 2]
      parameters: {temperature: [20 °C, 50 °C]}   # substituted into the XDL's <Parameters>
    timeout: 30 min            # wall clock per run
    faults:                    # optional: one device fault per run, at a random time
      kinds: [disconnect, mute, garble, stuck_stirrer]
      devices: [hotplate]
      window: [10 s, 120 s]    # on the run's clock

An experiment may also be a mapping ``{path: ..., parameters: ...}`` with its own
parameters, and ``parameters`` may be a list of mappings (explicit combinations, not a
product): a solubility curve pairs each temperature with the solute mass it needs.
Paths are read relative to the YAML's folder, then the working directory, then the
shipped trees/. Every problem is reported at once as ``file:line: message`` (exit 2).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from chembt.errors import Diagnostic, InputError, Location
from chembt.resources import DEFAULT_LAB, data_dir, tree_file
from chembt.units import UnitError, parse_quantity
from chembt.world.layout import load_lab
from chembt.xdl import parse_file

ROBOTS = ("panda7", "panda8")
FAULT_KINDS = ("disconnect", "mute", "garble", "stuck_stirrer")
DEFAULT_TIMEOUT_S = 30 * 60.0
DEFAULT_WINDOW_S = (10.0, 120.0)
_TOP_KEYS = {"name", "description", "runs", "timeout", "faults"}
_RUN_KEYS = {"experiments", "labs", "robots", "seeds", "parameters"}
_FAULT_KEYS = {"kinds", "devices", "window"}


@dataclass(frozen=True)
class Fault:
    """One injected fault: ``kind`` on ``device`` from ``at_s`` on the run's clock."""

    kind: str
    device: str
    at_s: float

    def as_json(self) -> dict:
        return {"kind": self.kind, "device": self.device, "at_s": self.at_s}


@dataclass(frozen=True)
class RunSpec:
    """One cell of the grid with its seed: what one ``chembt run`` is asked to do."""

    experiment: str  # as written in the YAML (the store's key)
    experiment_path: Path  # where it was found
    lab: str
    lab_path: Path
    robot: str
    seed: int
    parameters: dict = field(default_factory=dict)  # id -> text, as substituted
    fault: Fault | None = None

    @property
    def key(self) -> dict:
        """What identifies this run across invocations (resume compares these)."""
        return {
            "experiment": self.experiment,
            "lab": self.lab,
            "robot": self.robot,
            "seed": self.seed,
            "parameters": self.parameters,
            "fault": self.fault.as_json() if self.fault else None,
        }

    @property
    def cell(self) -> str:
        """The grid cell (everything but the seed), for success per cell."""
        parts = [Path(self.experiment).stem, Path(self.lab).stem, self.robot]
        parts += [f"{k}={v}" for k, v in sorted(self.parameters.items())]
        if self.fault:
            parts.append(f"{self.fault.kind}@{self.fault.device}")
        return " ".join(parts)

    @property
    def run_id(self) -> str:
        """A folder name: readable, and unique through a hash of the whole key."""
        digest = hashlib.sha1(json.dumps(self.key, sort_keys=True).encode()).hexdigest()[:8]
        words = [Path(self.experiment).stem, self.robot, f"s{self.seed}"]
        words += [_slug(f"{k}{v}") for k, v in sorted(self.parameters.items())]
        if self.fault:
            words.append(self.fault.kind)
        return "_".join(words) + "_" + digest


@dataclass
class CampaignSpec:
    name: str
    path: Path
    runs: list[RunSpec]
    timeout_s: float = DEFAULT_TIMEOUT_S
    description: str = ""
    faults: dict | None = None  # the YAML's faults section, normalised

    def as_json(self) -> dict:
        return {
            "name": self.name,
            "path": str(self.path),
            "timeout_s": self.timeout_s,
            "description": self.description,
            "faults": self.faults,
            "runs": [r.key for r in self.runs],
        }


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.=-]+", "", text.replace(" ", ""))[:40]


class _Reader:
    """Values with the line they came from: every problem collected, then raised together."""

    def __init__(self, path: Path, node: yaml.Node | None):
        self.path, self.node = path, node
        self.errors: list[Diagnostic] = []

    def node_at(self, *keys) -> yaml.Node | None:
        node = self.node
        for key in keys:
            if isinstance(node, yaml.MappingNode):
                node = next((v for k, v in node.value if getattr(k, "value", None) == key), None)
            elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
                node = node.value[key]
            else:
                return node
            if node is None:
                return None
        return node

    def error(self, keys: tuple, message: str) -> None:
        node = self.node_at(*keys) or self.node
        line = node.start_mark.line + 1 if node is not None else None
        column = node.start_mark.column + 1 if node is not None else None
        where = ".".join(str(k) for k in keys) or None
        self.errors.append(Diagnostic(Location(str(self.path), line, column, where), message))

    def unknown_keys(self, data: dict, allowed: set[str], keys: tuple) -> None:
        for key in data:
            if key not in allowed:
                self.error((*keys, key), f"unknown key {key!r}; expected one of {', '.join(sorted(allowed))}")

    def quantity(self, value, kind: str, keys: tuple) -> float | None:
        try:
            return parse_quantity(value, kind).value
        except UnitError as exc:
            self.error(keys, str(exc))
            return None

    def list_of(self, data: dict, key: str, keys: tuple, default: list) -> list:
        value = data.get(key, default)
        if value is None:
            return list(default)
        if not isinstance(value, list):
            value = [value]
        if not value:
            self.error((*keys, key), f"{key}: an empty list makes an empty campaign")
        return value


def find_file(text: str, base: Path) -> Path | None:
    """``text`` relative to the YAML's folder, the working directory, or the shipped trees/."""
    path = Path(text).expanduser()
    candidates = [path] if path.is_absolute() else [base / path, Path.cwd() / path, tree_file(text)]
    if not path.is_absolute() and len(path.parts) > 1 and path.parts[0] == "trees":
        candidates.append(data_dir("trees") / Path(*path.parts[1:]))
    return next((c for c in candidates if c.is_file()), None)


def load_campaign(path: str | Path) -> CampaignSpec:
    """Read and check a campaign YAML; InputError with every problem at file:line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(Diagnostic(Location(str(path)), "no such campaign file")) from None
    except IsADirectoryError:
        raise InputError(Diagnostic(Location(str(path)), "is a directory, expected a campaign (.yaml)")) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(Diagnostic(Location(str(path)), f"cannot read: {exc}")) from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise InputError(
            Diagnostic(
                Location(str(path), mark.line + 1 if mark else None, mark.column + 1 if mark else None),
                f"malformed YAML: {getattr(exc, 'problem', None) or exc}",
            )
        ) from None
    r = _Reader(path, node)
    if not isinstance(data, dict):
        raise InputError(Diagnostic(Location(str(path), 1), "a campaign is a mapping with name, runs and timeout"))
    spec = _build(r, data, path)
    if r.errors:
        raise InputError(r.errors)
    return spec


def _build(r: _Reader, data: dict, path: Path) -> CampaignSpec:
    r.unknown_keys(data, _TOP_KEYS, ())
    name = data.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name or ""):
        r.error(("name",), f"name: a word for the campaign's folder (letters, digits, _ . -), got {name!r}")
        name = path.stem
    timeout = DEFAULT_TIMEOUT_S
    if "timeout" in data:
        timeout = r.quantity(data["timeout"], "time", ("timeout",)) or DEFAULT_TIMEOUT_S
        if timeout <= 0:
            r.error(("timeout",), 'timeout: a positive wall-clock time per run, such as "30 min"')
    runs = data.get("runs")
    if not isinstance(runs, dict):
        r.error(("runs",), "runs: a mapping with experiments (and labs, robots, seeds, parameters)")
        return CampaignSpec(name, path, [], timeout)
    r.unknown_keys(runs, _RUN_KEYS, ("runs",))
    base = path.resolve().parent
    experiments = _experiments(r, runs, base)
    labs = []
    for i, lab in enumerate(r.list_of(runs, "labs", ("runs",), [DEFAULT_LAB])):
        found = find_file(str(lab), base)
        if found is None:
            r.error(("runs", "labs", i), f"no such lab layout: {lab}")
            continue
        try:
            labs.append((str(lab), found, load_lab(found)))
        except InputError as exc:
            r.errors.extend(exc.diagnostics)
    robots = []
    for i, robot in enumerate(r.list_of(runs, "robots", ("runs",), ["panda8"])):
        if robot not in ROBOTS:
            r.error(("runs", "robots", i), f"unknown robot {robot!r}; expected one of {', '.join(ROBOTS)}")
        else:
            robots.append(robot)
    seeds = []
    for i, seed in enumerate(r.list_of(runs, "seeds", ("runs",), [0])):
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            r.error(("runs", "seeds", i), f"a seed is a whole number >= 0, got {seed!r}")
        else:
            seeds.append(seed)
    faults = _faults(r, data.get("faults")) if "faults" in data else None
    if faults:
        for lab, _, layout in labs:
            for i, device in enumerate(faults["devices"]):
                if device not in layout.devices:
                    r.error(
                        ("faults", "devices", i),
                        f"lab {lab} has no device {device!r} (it has {', '.join(layout.devices)})",
                    )
    grid = []
    # seed by seed: a campaign stopped early has every cell of the grid for the seeds it ran
    for seed, (exp, exp_path, combos), (lab, lab_path, layout), robot in itertools.product(
        seeds, experiments, labs, robots
    ):
        for params in combos:
            for kind, device in itertools.product(faults["kinds"], faults["devices"]) if faults else [(None, None)]:
                if kind == "stuck_stirrer" and not _has_stirrer(layout, device):
                    continue  # a balance has no stirrer to get stuck
                fault = None
                if kind is not None:
                    fault = Fault(
                        kind, device, _fault_time(faults["window_s"], exp, lab, robot, seed, params, kind, device)
                    )
                grid.append(RunSpec(exp, exp_path, lab, lab_path, robot, seed, params, fault))
    return CampaignSpec(name, path, grid, timeout, str(data.get("description") or ""), faults)


def _has_stirrer(layout, device: str) -> bool:
    return device in layout.devices and layout.devices[device].model == "ika_ret_control_visc"


def _experiments(r: _Reader, runs: dict, base: Path) -> list[tuple[str, Path, list[dict]]]:
    """(as written, path, parameter combinations) per experiment; the parameters checked against its XDL."""
    shared = _combinations(r, runs.get("parameters"), ("runs", "parameters"))
    out = []
    for i, entry in enumerate(r.list_of(runs, "experiments", ("runs",), [])):
        keys = ("runs", "experiments", i)
        combos = shared
        if isinstance(entry, dict):
            r.unknown_keys(entry, {"path", "parameters"}, keys)
            if "parameters" in entry:
                combos = _combinations(r, entry["parameters"], (*keys, "parameters"))
            entry = entry.get("path")
        if not isinstance(entry, str):
            r.error(keys, f"an experiment is a path or a mapping with path and parameters, got {entry!r}")
            continue
        found = find_file(entry, base)
        if found is None:
            r.error(keys, f"no such experiment: {entry}")
            continue
        if any(combos):
            try:
                declared = declared_parameters(found)
            except InputError as exc:
                r.errors.extend(exc.diagnostics)
                continue
            if declared is None:
                r.error(keys, f"{entry}: parameters are for XDL experiments (<Parameters>), not a {found.suffix} file")
                continue
            for combo in combos:
                for pid in combo:
                    if pid not in declared:
                        known = ", ".join(sorted(declared)) or "none"
                        r.error(
                            keys, f"parameter {pid!r} is not declared in {entry}'s <Parameters> (declared: {known})"
                        )
        out.append((entry, found, combos))
    if "experiments" not in runs:
        r.error(("runs",), "runs: experiments is missing (the XDL files or BT.CPP trees to run)")
    return out


def _combinations(r: _Reader, value, keys: tuple) -> list[dict]:
    """``{id: [v1, v2]}`` -> the product; ``[{id: v}, ...]`` -> those combinations as given; values as text."""
    if value is None or value == {}:
        return [{}]
    if isinstance(value, dict):
        names, lists = [], []
        for pid, values in value.items():
            if not isinstance(values, list):
                values = [values]
            if not values:
                r.error((*keys, pid), f"parameter {pid!r}: an empty list of values")
                return [{}]
            names.append(str(pid))
            lists.append([_text(v) for v in values])
        return [dict(zip(names, combo)) for combo in itertools.product(*lists)]
    if isinstance(value, list) and all(isinstance(v, dict) for v in value) and value:
        return [{str(k): _text(v) for k, v in combo.items()} for combo in value]
    r.error(keys, "parameters: a mapping of lists ({temperature: [20 °C, 50 °C]}) or a list of mappings")
    return [{}]


def _text(value) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)


def _faults(r: _Reader, value) -> dict | None:
    keys = ("faults",)
    if not isinstance(value, dict):
        r.error(keys, "faults: a mapping with kinds (and devices, window)")
        return None
    r.unknown_keys(value, _FAULT_KEYS, keys)
    kinds = []
    for i, kind in enumerate(r.list_of(value, "kinds", keys, list(FAULT_KINDS))):
        if kind not in FAULT_KINDS:
            r.error((*keys, "kinds", i), f"unknown fault {kind!r}; expected one of {', '.join(FAULT_KINDS)}")
        else:
            kinds.append(kind)
    devices = [str(d) for d in r.list_of(value, "devices", keys, ["hotplate"])]
    window = value.get("window", list(DEFAULT_WINDOW_S))
    window_s = DEFAULT_WINDOW_S
    if not isinstance(window, list) or len(window) != 2:
        r.error((*keys, "window"), "window: [earliest, latest] on the run's clock, such as [10 s, 120 s]")
    else:
        lo, hi = (r.quantity(w, "time", (*keys, "window", i)) for i, w in enumerate(window))
        if lo is not None and hi is not None:
            if not 0 <= lo <= hi:
                r.error((*keys, "window"), f"window: 0 <= earliest <= latest, got {lo:g} s and {hi:g} s")
            window_s = (lo, hi)
    return {"kinds": kinds, "devices": devices, "window_s": list(window_s)}


def _fault_time(window_s, *key) -> float:
    """A random time in the window, the same for the same run on every invocation (resume)."""
    seed = int(hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:12], 16)
    lo, hi = window_s
    return round(float(np.random.default_rng(seed).uniform(lo, hi)), 2)


def declared_parameters(path: Path) -> set[str] | None:
    """The ids in an XDL file's <Parameters>; None for a file that is not XDL (a BT.CPP tree)."""
    if path.suffix.lower() != ".xdl":
        return None
    return set(parse_file(path).parameters)
