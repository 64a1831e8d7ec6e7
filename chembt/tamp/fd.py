"""Fast Downward, from the up-fast-downward wheel, run as a subprocess.

We never import ``up_fast_downward`` (its ``__init__`` needs unified_planning); we locate
its ``downward/fast-downward.py`` driver and run it with the current interpreter. Every
call gets its own temporary directory, because the planner writes ``output.sas`` and
``sas_plan`` into its working directory and parallel calls would overwrite each other.
The environment drops PYTHONPATH so that a PyPI package called ``pddl`` can never shadow
the translator's own ``pddl`` module (library-notes.md).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from chembt.errors import ChembtError

# lama-first: greedy best-first search with FF and landmarks, the first plan it finds.
# Our problems are small and we want a plan quickly, not an optimal one.
DEFAULT_SEARCH = ("--alias", "lama-first")


class PlannerUnavailable(ChembtError):
    """Fast Downward is not installed where the up-fast-downward wheel puts it."""

    exit_code = 3


@dataclass
class FDResult:
    plan: list[tuple[str, tuple[str, ...]]] | None  # None when the problem is unsolvable
    time_s: float
    log: str
    timed_out: bool = False


@lru_cache(maxsize=1)
def driver_path() -> Path:
    spec = importlib.util.find_spec("up_fast_downward")
    if spec is None or not spec.submodule_search_locations:
        raise PlannerUnavailable("Fast Downward not found: install the PyPI package up-fast-downward")
    for location in spec.submodule_search_locations:
        candidate = Path(location) / "downward" / "fast-downward.py"
        if candidate.is_file():
            return candidate
    raise PlannerUnavailable("up-fast-downward is installed but downward/fast-downward.py is missing")


def solve(domain_text: str, problem_text: str, timeout_s: float = 60.0, search: tuple[str, ...] = DEFAULT_SEARCH) -> FDResult:
    """Run Fast Downward on a domain and a problem (PDDL text); parse the plan it writes."""
    start = time.perf_counter()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    with tempfile.TemporaryDirectory(prefix="chembt-fd-") as tmp:
        work = Path(tmp)
        (work / "domain.pddl").write_text(domain_text)
        (work / "problem.pddl").write_text(problem_text)
        cmd = [sys.executable, str(driver_path()), "--plan-file", "sas_plan", *search, "domain.pddl", "problem.pddl"]
        try:
            proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=max(timeout_s, 1.0))
        except subprocess.TimeoutExpired:
            return FDResult(None, time.perf_counter() - start, "Fast Downward timed out", timed_out=True)
        log = proc.stdout + proc.stderr
        plan_file = work / "sas_plan"
        if proc.returncode == 0 and plan_file.is_file():
            return FDResult(parse_plan(plan_file.read_text()), time.perf_counter() - start, log)
        # 11/12: unsolvable (proved / incomplete search); 10: translator proved unsolvable
        if proc.returncode in (10, 11, 12):
            return FDResult(None, time.perf_counter() - start, log)
        raise RuntimeError(f"Fast Downward failed with exit code {proc.returncode}:\n{log[-2000:]}")


def parse_plan(text: str) -> list[tuple[str, tuple[str, ...]]]:
    """``(pick a b)`` lines into (name, args); ``;`` lines are comments (the cost)."""
    steps = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith(";"):
            continue
        parts = line.strip("()").split()
        steps.append((parts[0].lower(), tuple(p.lower() for p in parts[1:])))
    return steps
