"""The tick loop: tick the tree, step the backend, record, and halt cleanly.

One control period: tick the tree once (skills start motions and device changes and
return at once), record every status change and progress, refresh the view, then let
the clock advance the backend by the period. While the backend is quiescent (nothing
moving, held or in flight: stirring, heating, waiting, looking) the period may be the
backend's longer ``idle_period``: a stir of minutes then costs a tenth of the ticks. The run ends when the root succeeds (done)
or fails, or on Ctrl-C or any fault (aborted). Whatever ends it, the running skills are
interrupted (their ``terminate`` runs), the backend is made safe (heaters and stirrers
off, the arm stopped) and the record keeps every event up to that moment, then the
summary; an aborted run's exit code is 4.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass, field
from pathlib import Path

import py_trees
from py_trees.common import Status

from chembt.bt.clock import RunClock
from chembt.bt.decorators import _failure_reason
from chembt.bt.record import RunRecord
from chembt.bt.skill import Skill, SkillContext, results
from chembt.errors import AbortedError, ChembtError

EXIT_DONE = 0
EXIT_ABORTED = AbortedError.exit_code


@dataclass
class RunOutcome:
    outcome: str  # "done" | "aborted"
    reason: str
    results: dict
    sim_time_s: float
    wall_time_s: float
    ticks: int = 0
    record_dir: Path | None = None
    summary: dict = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return EXIT_DONE if self.outcome == "done" else EXIT_ABORTED


class Executive:
    """Runs a compiled tree on a backend through a clock, into a record.

    ``view`` is anything with ``update(executive)`` and ``close(outcome)`` (chembt.bt.live).
    ``max_sim_time_s`` bounds the run on its own clock (a safety net against a tree that
    never finishes).
    """

    progress_period_s = 0.2

    def __init__(
        self,
        root: py_trees.behaviour.Behaviour,
        context: SkillContext,
        clock: RunClock,
        record: RunRecord,
        experiment: str = "",
        view=None,
        control_period: float | None = None,
        max_sim_time_s: float | None = None,
    ):
        self.root = root
        self.context = context
        self.clock = clock
        self.record = record
        self.experiment = experiment
        self.view = view
        backend = context.backend
        self.control_period = float(control_period or getattr(backend, "control_period", 0.01))
        idle = getattr(backend, "idle_period", None)
        self.idle_period = max(float(idle), self.control_period) if idle else self.control_period
        self.max_sim_time_s = max_sim_time_s
        self.ticks = 0
        self._status: dict = {}
        self._running: dict = {}
        self._progress_at: dict = {}
        self.record.clock = clock
        context.record = record

    # -- bookkeeping called by the visitor and after each tick ----------------------
    def _note(self, node) -> None:
        status = node.status
        key = node.id
        if self._status.get(key) == status:
            if status == Status.RUNNING and isinstance(node, Skill):
                self._note_progress(node)
            return
        self._status[key] = status
        fields = {"node": node.name, "id": str(key)[:8], "status": status.name}
        if isinstance(node, Skill):
            fields["skill"] = node.manifest.name
            fields["run"] = node.runs
        if node.feedback_message:
            fields["message"] = node.feedback_message
        self.record.event("status", **fields)
        if self.view is not None and hasattr(self.view, "on_status"):
            self.view.on_status(node, self.clock.now())
        if status == Status.RUNNING:
            self._running[key] = node
        else:
            self._running.pop(key, None)
        if isinstance(node, Skill):
            self._note_progress(node, force=True)

    def _note_progress(self, node: Skill, force: bool = False) -> None:
        if node.progress is None:
            return
        now = self.clock.now()
        key = node.id
        last = self._progress_at.get(key)
        if last is not None and last[1] == node.progress:
            return
        if not force and last is not None and now - last[0] < self.progress_period_s:
            return
        self._progress_at[key] = (now, node.progress)
        done, total, unit = node.progress
        self.record.event("progress", node=node.name, skill=node.manifest.name, run=node.runs, done=done, total=total, unit=unit)

    def _sweep_interrupted(self) -> None:
        """Nodes stopped by a parent (a timeout, a halt) are not visited: note them too."""
        for key, node in list(self._running.items()):
            if node.status != Status.RUNNING:
                self._note(node)

    def running_skills(self) -> list[Skill]:
        return [n for n in self._running.values() if isinstance(n, Skill)]

    # -- the loop ----------------------------------------------------------------------
    def run(self) -> RunOutcome:
        backend = self.context.backend
        py_trees.blackboard.Blackboard.storage.clear()
        note = self._note
        if backend is not None:
            backend.set_event_sink(self.record.device_sink)
        self.record.event("run_start", experiment=self.experiment, control_period_s=self.control_period, simulated=self.clock.simulated)
        outcome, reason = "aborted", ""
        try:
            for node in self.root.iterate():
                node.setup()
            while True:
                for node in self.root.tick():  # what py_trees' BehaviourTree.tick does, without its overhead
                    note(node)
                self.ticks += 1
                self._sweep_interrupted()
                if self.view is not None:
                    self.view.update(self)
                if self.root.status == Status.SUCCESS:
                    outcome, reason = "done", "every step finished"
                    break
                if self.root.status == Status.FAILURE:
                    reason = _failure_reason(self.root)
                    self.record.event("fault", reason=reason, source="tree")
                    break
                if self.max_sim_time_s is not None and self.clock.now() > self.max_sim_time_s:
                    reason = f"run exceeded its time limit of {self.max_sim_time_s:g} s on the run clock"
                    self.record.event("fault", reason=reason, source="executive")
                    break
                self.clock.advance(self._period(backend))
        except KeyboardInterrupt:
            reason = "interrupted (Ctrl-C)"
            self.record.event("fault", reason=reason, source="user")
        except ChembtError as exc:
            reason = f"{type(exc).__name__}: {exc}"
            self.record.event("fault", reason=reason, source="skill")
        except Exception as exc:  # a bug must still leave the lab safe and the record kept
            reason = f"internal error: {type(exc).__name__}: {exc}"
            self.record.event("fault", reason=reason, source="internal", traceback=traceback.format_exc())
        finally:
            self._halt(outcome)
        found = results()
        sim_time = self.clock.now()
        wall = self.record.wall_time_s()
        summary = self.record.write_summary(self.experiment, outcome, reason, found, sim_time, wall)
        try:
            self.record.write_plots()
        except Exception as exc:  # a plot must never lose the summary
            self.record.event("plot_failed", reason=f"{type(exc).__name__}: {exc}")
        self.record.event("run_end", outcome=outcome, reason=reason, ticks=self.ticks, sim_time_s=sim_time, wall_time_s=wall)
        self.record.close()
        result = RunOutcome(outcome, reason, found, sim_time, wall, self.ticks, self.record.directory, summary)
        if self.view is not None:
            self.view.close(result)
        return result

    def _period(self, backend) -> float:
        """The next period: the control period, or the idle period while the backend is quiescent
        (asked after the tick, so a motion a skill has just started is followed closely)."""
        quiescent = getattr(backend, "quiescent", None)
        if self.idle_period > self.control_period and quiescent is not None and quiescent():
            return self.idle_period
        return self.control_period

    def _halt(self, outcome: str) -> None:
        """Interrupt what runs, make the lab safe, keep the record. Never raises."""
        backend = self.context.backend
        if self.root.status == Status.RUNNING:
            try:
                self.root.stop(Status.INVALID)  # each running skill's terminate() leaves its hardware safe
            except Exception as exc:
                self.record.event("fault", reason=f"while interrupting the tree: {type(exc).__name__}: {exc}", source="halt")
            self._sweep_interrupted()
        if backend is not None:
            backend.safe_stop()
            self.record.event("safe_stop", outcome=outcome, what="heaters and stirrers off, arm stopped")


def run_tree(root, context: SkillContext, clock: RunClock, record: RunRecord, **kwargs) -> RunOutcome:
    """Run ``root`` to its end and return the outcome (the record is written)."""
    return Executive(root, context, clock, record, **kwargs).run()
