"""The executive: py_trees' BehaviourTree drives the run; visitors and handlers record it.

The tree is a :class:`py_trees.trees.BehaviourTree`. Before the first tick the executive
calls ``tree.setup()`` (each skill's checks against the lab: an InputError then, exit 2,
before anything moves) and installs the run's :class:`SceneBelief` on the cleared
blackboard. Each control period is one ``tree.tick()``: skills start motions and device
changes and return at once; a visitor records every status change (and tells the live
view); post-tick handlers record progress, note nodes a parent interrupted, refresh the
view, decide whether the run is over and otherwise let the clock advance the backend by
the period. While the backend is quiescent (nothing moving, held or in flight: stirring,
heating, waiting, looking) the period may be the backend's longer ``idle_period``: a stir
of minutes then costs a tenth of the ticks. The run ends when the root succeeds (done)
or fails, or on Ctrl-C or any fault (aborted). Whatever ends it, the running skills are
interrupted (their ``terminate`` runs), ``tree.shutdown()`` runs, the backend is made safe
(heaters and stirrers off, the arm stopped) and the record keeps every event up to that
moment, then the summary; an aborted run's exit code is 4.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass, field
from pathlib import Path

import py_trees
from py_trees.common import Status

from chembt.bt.belief import SceneBelief, install
from chembt.bt.clock import RunClock
from chembt.bt.decorators import _failure_reason
from chembt.bt.record import RunRecord
from chembt.bt.skill import Skill, SkillContext, results
from chembt.errors import AbortedError, ChembtError, Diagnostic, InputError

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
    stop_failures: list = field(default_factory=list)  # chembt.capabilities.StopFailure: what may still be on

    @property
    def exit_code(self) -> int:
        return EXIT_DONE if self.outcome == "done" else EXIT_ABORTED


class RunTree(py_trees.trees.BehaviourTree):
    """py_trees' BehaviourTree, ticked as py_trees ticks it; the pass of "full" visitors over every node
    after the tick is made only when some visitor asks for it (none of the executive's does: at a
    hundred ticks a second, walking a 150-node tree each tick cost more than the tick itself)."""

    def tick(self, pre_tick_handler=None, post_tick_handler=None) -> None:
        if any(v.full for v in self.visitors):
            super().tick(pre_tick_handler, post_tick_handler)
            return
        if pre_tick_handler is not None:
            pre_tick_handler(self)
        for handler in self.pre_tick_handlers:
            handler(self)
        visitors = self.visitors
        for visitor in visitors:
            visitor.initialise()
        for node in self.root.tick():
            for visitor in visitors:
                node.visit(visitor)
        for visitor in visitors:
            visitor.finalise()
        for handler in self.post_tick_handlers:
            handler(self)
        if post_tick_handler is not None:
            post_tick_handler(self)
        self.count += 1


class StatusVisitor(py_trees.visitors.VisitorBase):
    """Visits each node ticked: its status changes go to the record (and the live view)."""

    def __init__(self, executive: Executive):
        super().__init__(full=False)
        self.executive = executive

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        self.executive._note(behaviour)


class Executive:
    """Runs a compiled tree on a backend through a clock, into a record.

    ``view`` is anything with ``update(executive)`` and ``close(outcome)`` (and optionally
    ``on_status(node, t)``; chembt.bt.live): the post-tick handler and the visitor call them.
    ``max_sim_time_s`` bounds the run on its own clock (a safety net against a tree that
    never finishes). ``belief`` is the scene as the run starts believing it (the look-around's);
    None: every vessel where the layout puts it.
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
        belief: SceneBelief | None = None,
    ):
        self.root = root
        self.tree = RunTree(root)
        self.tree.visitors.append(StatusVisitor(self))  # the record (and the view's status lines)
        self.tree.add_post_tick_handler(lambda tree: self._sweep_interrupted())  # the record: what a parent stopped
        if view is not None:
            self.tree.add_post_tick_handler(lambda tree: view.update(self))  # the live view
        self.tree.add_post_tick_handler(self._after_tick)  # the run: over, or the clock advances
        self.belief = belief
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
        self._end: tuple[str, str] | None = None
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
        self.record.event(
            "progress", node=node.name, skill=node.manifest.name, run=node.runs, done=done, total=total, unit=unit
        )

    def _sweep_interrupted(self) -> None:
        """Nodes stopped by a parent (a timeout, a halt) are not visited: note them too."""
        for node in list(self._running.values()):
            if node.status != Status.RUNNING:
                self._note(node)

    def running_skills(self) -> list[Skill]:
        return [n for n in self._running.values() if isinstance(n, Skill)]

    @property
    def ticks(self) -> int:
        return self.tree.count

    # -- the run -------------------------------------------------------------------------
    def setup(self) -> None:
        """Fresh blackboard and belief; every node's ``setup`` (the skills' checks), all problems together.

        Raises InputError (nothing has moved yet) naming each node whose arguments the lab cannot serve.
        """
        py_trees.blackboard.Blackboard.storage.clear()
        install(self.belief if self.belief is not None else SceneBelief.from_lab(self.context.lab, self.clock.now()))
        problems: list[Diagnostic] = []
        self.tree.setup(problems=problems)
        if problems:
            raise InputError(problems)

    def _after_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        """Post-tick handler, the last: end the run, or let the clock advance the backend by a period."""
        status = self.root.status
        if status == Status.SUCCESS:
            self._end = ("done", "every step finished")
        elif status == Status.FAILURE:
            reason = _failure_reason(self.root)
            self.record.event("fault", reason=reason, source="tree")
            self._end = ("aborted", reason)
        elif self.max_sim_time_s is not None and self.clock.now() > self.max_sim_time_s:
            reason = f"run exceeded its time limit of {self.max_sim_time_s:g} s on the run clock"
            self.record.event("fault", reason=reason, source="executive")
            self._end = ("aborted", reason)
        else:
            self.clock.advance(self._period(self.context.backend))

    def run(self) -> RunOutcome:
        backend = self.context.backend
        self._end = None
        try:
            self.setup()
        except ChembtError as exc:  # nothing has moved: the record says why and is closed, the error is the caller's
            problems = (
                [str(d) for d in exc.diagnostics] if isinstance(exc, InputError) else [f"{type(exc).__name__}: {exc}"]
            )
            self.record.event("setup_failed", problems=problems)
            self.record.close()
            raise
        if backend is not None:
            backend.set_event_sink(self.record.device_sink)
        self.record.event(
            "run_start",
            experiment=self.experiment,
            control_period_s=self.control_period,
            simulated=self.clock.simulated,
        )
        outcome, reason = "aborted", ""
        try:
            while self._end is None:
                self.tree.tick()
            outcome, reason = self._end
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
        self.record.event(
            "run_end", outcome=outcome, reason=reason, ticks=self.ticks, sim_time_s=sim_time, wall_time_s=wall
        )
        self.record.close()
        result = RunOutcome(
            outcome, reason, found, sim_time, wall, self.ticks, self.record.directory, summary, self.stop_failures
        )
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
                self.record.event(
                    "fault", reason=f"while interrupting the tree: {type(exc).__name__}: {exc}", source="halt"
                )
            self._sweep_interrupted()
        try:
            self.tree.shutdown()
        except Exception as exc:
            self.record.event(
                "fault", reason=f"while shutting the tree down: {type(exc).__name__}: {exc}", source="halt"
            )
        self.stop_failures = []
        if backend is not None:
            self.stop_failures = list(backend.safe_stop() or [])  # the stops that failed: those parts may still be on
            what = (
                "; ".join(map(str, self.stop_failures))
                if self.stop_failures
                else "heaters and stirrers off, arm stopped"
            )
            self.record.event("safe_stop", outcome=outcome, what=what, failed=[f.as_json() for f in self.stop_failures])


def run_tree(root, context: SkillContext, clock: RunClock, record: RunRecord, **kwargs) -> RunOutcome:
    """Run ``root`` to its end and return the outcome (the record is written)."""
    return Executive(root, context, clock, record, **kwargs).run()
