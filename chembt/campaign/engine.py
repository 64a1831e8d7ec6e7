"""The campaign engine: jobs on Ray, each in a worker process, with a wall-clock limit and one retry.

A local Ray by default (``Engine(workers=N)``: ``ray.init(num_cpus=N)``), or an existing
cluster (``Engine(address="host:6379")``, started with ``ray start --head``), with no other
change. Every evaluation of chembt runs here (tools/eval_*.py), so there is one pool.

* A job is a top-level function and its arguments; with ``fresh_process`` (the default)
  its task runs in a worker that exits afterwards (``max_calls=1``), so pybullet's and
  OMPL's process-wide state never leaks from one job into the next.
* At most as many jobs are in flight as the cluster has CPUs, so a job's clock starts
  when it starts; one running past its ``timeout_s`` is cancelled with its worker killed
  (``ray.cancel(force=True)``) and reported failed, not retried.
* A job that raises, or whose worker or machine dies, is retried once (explicit
  bookkeeping, so the result says both reasons), then reported failed; the others go on.
* Ctrl-C cancels the jobs in flight (each gets KeyboardInterrupt: a ``chembt run`` child
  is halted safely) and re-raises.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import ray
from ray.exceptions import GetTimeoutError, RayError, RayTaskError

POLL_S = 0.2
CANCEL_WAIT_S = 40.0


@dataclass
class Job:
    """One unit of work: ``fn(*args)`` in a worker."""

    key: str
    fn: Callable
    args: tuple = ()
    timeout_s: float | None = None
    fresh_process: bool = True
    label: str = ""


@dataclass
class JobResult:
    key: str
    value: Any = None
    error: str | None = None  # why it failed (after the retry), None when it succeeded
    attempts: int = 1
    first_error: str | None = None  # the first attempt's failure when it was retried
    wall_s: float = 0.0
    timed_out: bool = False

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass
class EngineStats:
    startup_s: float | None = None
    submitted: int = 0
    retried: int = 0
    cancelled: int = 0
    timings: list = field(default_factory=list)  # (key, submitted at, finished at) in perf_counter seconds


def _call(fn: Callable, args: tuple):
    return fn(*args)


_IN_FRESH_WORKER = ray.remote(max_calls=1)(_call)  # the worker exits after the task
_IN_ANY_WORKER = ray.remote(_call)


def describe(exc: BaseException) -> str:
    """One line that says why a task failed: the job's own exception, or what happened to its worker."""
    if isinstance(exc, RayTaskError):
        cause = exc.cause if getattr(exc, "cause", None) is not None else exc
        if isinstance(cause, RayError) and cause is not exc:
            return describe(cause)
        return f"{type(cause).__name__}: {str(cause).strip().splitlines()[-1] if str(cause).strip() else ''}"[:500]
    text = str(exc).strip().splitlines()
    name = type(exc).__name__
    if name == "WorkerCrashedError" or "worker" in name.lower():
        return f"the worker process died ({name}: {text[0][:200] if text else ''})"
    if name in ("NodeDiedError", "LocalRayletDiedError"):
        return f"the machine running it left the cluster ({name})"
    return f"{name}: {text[0][:300] if text else ''}"


class Engine:
    """Ray started here with ``workers`` CPUs, or joined at ``address``; a context manager."""

    def __init__(
        self,
        workers: int | None = None,
        address: str | None = None,
        retries: int = 1,
        pythonpath: list[str] | None = None,
    ):
        """``pythonpath``: folders the workers import from too (a tool's own modules, such as tools/)."""
        if workers is not None and workers < 1:
            raise ValueError(f"workers: at least 1, got {workers}")
        self.workers, self.address, self.retries = workers, address, retries
        self.pythonpath = [str(p) for p in pythonpath or []]
        self.stats = EngineStats()
        self._started_here = False

    def __enter__(self) -> Engine:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        t0 = time.perf_counter()
        if not ray.is_initialized():
            options: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "logging_level": "ERROR",
                "configure_logging": True,
            }
            if self.pythonpath:
                path = os.pathsep.join([*self.pythonpath, *filter(None, [os.environ.get("PYTHONPATH")])])
                options["runtime_env"] = {"env_vars": {"PYTHONPATH": path}}
            if self.address:
                ray.init(address=self.address, **options)
            else:
                ray.init(
                    address="local", num_cpus=self.workers or os.cpu_count() or 1, **options
                )  # never a stray cluster
            self._started_here = True
        self.stats.startup_s = time.perf_counter() - t0

    def close(self) -> None:
        if self._started_here and ray.is_initialized():
            ray.shutdown()
        self._started_here = False

    @property
    def capacity(self) -> int:
        """Jobs in flight at once: the CPUs Ray offers (``workers`` when started here)."""
        cpus = int(ray.cluster_resources().get("CPU", 1))
        return max(1, min(cpus, self.workers) if (self.workers and not self.address) else cpus)

    def _submit(self, job: Job):
        self.stats.submitted += 1
        remote = _IN_FRESH_WORKER if job.fresh_process else _IN_ANY_WORKER
        return remote.options(max_retries=0, num_cpus=1, name=job.label or job.key).remote(job.fn, job.args)

    def run(self, jobs: Iterable[Job]) -> Iterator[JobResult]:
        """Yield each job's result as it finishes (in finishing order)."""
        pending = deque(jobs)
        running: dict = {}  # ref -> [job, attempt, started, first_error]
        capacity = self.capacity
        try:
            while pending or running:
                while pending and len(running) < capacity:
                    job = pending.popleft()
                    running[self._submit(job)] = [job, 1, time.perf_counter(), None]
                ready, _ = ray.wait(list(running), num_returns=1, timeout=POLL_S)
                for ref in ready:
                    yield from self._finished(ref, running)
                yield from self._time_out(running)
        except BaseException:
            self._cancel_all(running)
            raise

    def _finished(self, ref, running: dict) -> Iterator[JobResult]:
        job, attempt, started, first = running.pop(ref)
        wall = time.perf_counter() - started
        try:
            value = ray.get(ref)
        except (RayError, GetTimeoutError) as exc:
            reason = describe(exc)
            if attempt <= self.retries:
                self.stats.retried += 1
                running[self._submit(job)] = [job, attempt + 1, time.perf_counter(), reason]
                return
            yield JobResult(job.key, error=reason, attempts=attempt, first_error=first, wall_s=wall)
            return
        self.stats.timings.append((job.key, started, time.perf_counter()))
        yield JobResult(job.key, value=value, attempts=attempt, first_error=first, wall_s=wall)

    def _time_out(self, running: dict) -> Iterator[JobResult]:
        now = time.perf_counter()
        for ref, (job, attempt, started, first) in list(running.items()):
            if job.timeout_s is not None and now - started > job.timeout_s:
                ray.cancel(ref, force=True)  # kills the worker, and with it whatever the job started in-process
                self.stats.cancelled += 1
                running.pop(ref)
                yield JobResult(
                    job.key,
                    error=f"timed out after {job.timeout_s:g} s of wall clock (worker killed)",
                    attempts=attempt,
                    first_error=first,
                    wall_s=now - started,
                    timed_out=True,
                )

    def _cancel_all(self, running: dict) -> None:
        """Ctrl-C: each job in flight gets KeyboardInterrupt (a run's child halts safely), then we wait a little."""
        refs = list(running)
        for ref in refs:
            try:
                ray.cancel(ref, force=False)
            except RayError:
                pass
        if refs:
            try:
                ray.wait(refs, num_returns=len(refs), timeout=CANCEL_WAIT_S)
            except (RayError, KeyboardInterrupt):
                pass
        running.clear()


def map_jobs(jobs: Iterable[Job], workers: int | None = None, address: str | None = None) -> list[JobResult]:
    """Run ``jobs`` on a local (or the given) Ray and return every result, in the jobs' order."""
    jobs = list(jobs)
    order = {job.key: i for i, job in enumerate(jobs)}
    with Engine(workers=workers, address=address) as engine:
        results = list(engine.run(jobs))
    return sorted(results, key=lambda r: order[r.key])
