"""Fast Downward, from the up-fast-downward wheel, run as a subprocess.

We never import ``up_fast_downward`` (its ``__init__`` needs unified_planning); we locate
the wheel's ``downward`` folder and run its two components directly, as its driver
``fast-downward.py`` would: the translator (``python -S -m fast_downward.translate`` with
only the build's ``bin`` on PYTHONPATH, so that no PyPI package called ``pddl`` can shadow
the translator's own, library-notes.md) and the ``downward`` search binary. Skipping the
driver and the site-packages scan saves about half the CPU time of a call, which the
focused algorithm makes many of. Every call gets its own temporary directory, because
the components write ``output.sas`` and ``sas_plan`` into it and parallel calls would
overwrite each other.

The time limit is CPU time (RLIMIT_CPU on each component), not wall time, so that a plan
does not depend on what else runs on the machine; a wall-clock limit remains only as a
safety stop (chembt.effort). The translator runs with a fixed PYTHONHASHSEED, and each call
charges its effort to chembt.effort by its size: a call, the problem's atoms, the translated task's
size and the states the search evaluated (a flat charge per call made a 35 000-fact problem, many
seconds of translating, cost what a 500-fact one does).
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from chembt import effort
from chembt.errors import ChembtError

# lama-first (the driver's alias, written out): lazy greedy best-first search with FF and
# landmarks, the first plan it finds. Our problems are small; we want a plan quickly.
LAMA_FIRST = (
    "--search",
    "let(hlm,eval_modify_costs(landmark_sum(lm_factory=lm_reasonable_orders_hps(lm_rhw()),pref=false),cost_type=one),"
    "let(hff,eval_modify_costs(ff(),cost_type=one),"
    "lazy_greedy([hff,hlm],preferred=[hff,hlm],cost_type=one,reopen_closed=false)))",
)
DEFAULT_SEARCH = LAMA_FIRST

OUT_OF_TIME = {21, 23, -signal.SIGXCPU, -signal.SIGKILL}
"""Exit codes of a component stopped by its CPU limit: the driver's TRANSLATE_OUT_OF_TIME and
SEARCH_OUT_OF_TIME, or the signals RLIMIT_CPU sends (SIGXCPU at the soft limit, SIGKILL at the hard)."""

_EVALUATED = re.compile(r"Evaluated (\d+) state")
_TASK_SIZE = re.compile(r"Translator task size: (\d+)")


class PlannerUnavailable(ChembtError):
    """Fast Downward is not installed where the up-fast-downward wheel puts it."""

    exit_code = 3


@dataclass
class FDResult:
    plan: list[tuple[str, tuple[str, ...]]] | None  # None when the problem is unsolvable
    time_s: float
    log: str
    timed_out: bool = False  # a component reached its CPU limit (or the wall-clock safety stop)
    safety_stopped: bool = False  # the wall-clock safety stop ended it (an overloaded machine)


@lru_cache(maxsize=1)
def downward_dir() -> Path:
    """The wheel's ``downward`` folder (driver, translator, search binary)."""
    spec = importlib.util.find_spec("up_fast_downward")
    if spec is None or not spec.submodule_search_locations:
        raise PlannerUnavailable("Fast Downward not found: install the PyPI package up-fast-downward")
    for location in spec.submodule_search_locations:
        candidate = Path(location) / "downward"
        if (candidate / "builds" / "release" / "bin" / "downward").is_file():
            return candidate
    raise PlannerUnavailable("up-fast-downward is installed but its downward/builds/release/bin is missing")


def solve(
    domain_text: str, problem_text: str, timeout_s: float = 60.0, search: tuple[str, ...] = DEFAULT_SEARCH
) -> FDResult:
    """Run Fast Downward on a domain and a problem (PDDL text); parse the plan it writes.

    ``timeout_s``: CPU seconds each component (translator, search) may take."""
    start = time.perf_counter()
    bin_dir = downward_dir() / "builds" / "release" / "bin"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONPATH"] = str(bin_dir)
    env["PYTHONHASHSEED"] = "0"  # the translator's sets and dicts in one order, whatever the caller's seed
    cpu_s = max(1, math.ceil(timeout_s))
    safety = effort.Budget(cpu_s)  # only its wall-clock safety stop is used here

    charge_size(problem_text)
    with tempfile.TemporaryDirectory(prefix="chembt-fd-") as tmp:
        work = Path(tmp)
        (work / "domain.pddl").write_text(domain_text)
        (work / "problem.pddl").write_text(problem_text)
        translate = [
            sys.executable,
            "-S",
            "-m",
            "fast_downward.translate",
            "domain.pddl",
            "problem.pddl",
            "--sas-file",
            "output.sas",
        ]
        search_cmd = [str(bin_dir / "downward"), *search, "--internal-plan-file", "sas_plan"]
        log = ""
        try:
            proc = _run_limited(translate, cpu_s, safety.wall_limit, cwd=work, env=env)
            log += proc.stdout + proc.stderr
            charge_translated(proc.stdout)
            if proc.returncode in OUT_OF_TIME:
                return FDResult(None, time.perf_counter() - start, log + "\ntranslator: CPU limit", timed_out=True)
            if proc.returncode != 0:
                if proc.returncode == 10:  # the translator proved the task unsolvable
                    return FDResult(None, time.perf_counter() - start, log)
                raise RuntimeError(
                    f"Fast Downward's translator failed with exit code {proc.returncode}:\n{log[-2000:]}"
                )
            with open(work / "output.sas") as sas:
                proc = _run_limited(
                    search_cmd, cpu_s, max(safety.wall_limit - safety.wall_s(), 0.1), cwd=work, stdin=sas
                )
            log += proc.stdout + proc.stderr
        except subprocess.TimeoutExpired:
            why = f"\nFast Downward: {safety.safety_message()}"
            return FDResult(None, time.perf_counter() - start, log + why, timed_out=True, safety_stopped=True)
        evaluated = _EVALUATED.findall(log)
        if evaluated:
            effort.charge("fd_state", int(evaluated[-1]))
        if proc.returncode in OUT_OF_TIME:
            return FDResult(None, time.perf_counter() - start, log + "\nsearch: CPU limit", timed_out=True)
        plan_file = work / "sas_plan"
        if proc.returncode == 0 and plan_file.is_file():
            return FDResult(parse_plan(plan_file.read_text()), time.perf_counter() - start, log)
        # 11: proved unsolvable, 12: search space exhausted without a plan
        if proc.returncode in (11, 12):
            return FDResult(None, time.perf_counter() - start, log)
        raise RuntimeError(f"Fast Downward's search failed with exit code {proc.returncode}:\n{log[-2000:]}")


def charge_size(problem_text: str) -> None:
    """A call's effort before it runs: starting the two components, and the translator's reading and grounding
    of the problem, by its size (one unit per atom, counted as its parentheses: a 35 000-fact problem costs
    seconds, a 500-fact one a fraction of a second). Only the text counts, never the clock."""
    effort.charge("fd_call")
    effort.charge("fd_atom", problem_text.count("("))


def charge_translated(translator_stdout: str) -> None:
    """The translator's work that grows with the grounded task rather than with its input (its "task size":
    variables' values, operators' and axioms' conditions and effects); deterministic (PYTHONHASHSEED fixed)."""
    found = _TASK_SIZE.search(translator_stdout)
    if found:
        effort.charge("fd_task", int(found.group(1)))


def _run_limited(cmd: list[str], cpu_s: int, wall_s: float, **kwargs) -> subprocess.CompletedProcess:
    """subprocess.run with the child's CPU time limited to ``cpu_s`` (RLIMIT_CPU) and a wall-clock safety stop.

    The limit is set on the started child (prlimit) rather than by a preexec_fn: a preexec_fn makes
    Python fork the whole planner process (hundreds of MB of page tables) and run Python in the
    child, instead of a cheap vfork: 5-10 ms per component, 12 components in a NaCl plan.
    RLIMIT_CPU counts all the CPU the child has used, so the instants before prlimit count too.
    """
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs) as proc:
        try:
            resource.prlimit(proc.pid, resource.RLIMIT_CPU, (cpu_s, cpu_s + 1))
        except ProcessLookupError:  # it has finished already: nothing left to limit
            pass
        try:
            stdout, stderr = proc.communicate(timeout=wall_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            raise
        return subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr)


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
