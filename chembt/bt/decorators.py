"""Decorators that carry the refinement only execution can do.

- :class:`Retry`: a motion that failed (tracking lost, grasp missed) is planned again
  from where the arm is now and tried again, a bounded number of times.
- :class:`RefineBeforeGrasp`: look at the object again from close by; when it moved
  within bounds, update the belief and replan the approach (the paper's refinement);
  when it moved further, fail rather than grab at a guess.
- :class:`RepeatUntil`: run a body, then a sensing skill; repeat until the sensing skill
  says its condition holds (SUCCESS), at most ``max_iterations`` times. The sensing
  skill's FAILURE means "not yet"; a failure inside the body is a real failure.
- :class:`Timeout`: on the run's clock, not the wall clock (py_trees' own Timeout uses
  time.monotonic, which would make a simulated three-minute stir time out never or
  always).

py_trees semantics kept in mind (library-notes.md): after a failed attempt these
decorators return RUNNING, so each new attempt starts on the next tick; none of them
loops forever.
"""

from __future__ import annotations

import numpy as np
import py_trees
from py_trees.common import Status

from chembt.bt.belief import SCENE_KEY, SceneBelief
from chembt.bt.skill import Skill, SkillContext


def leaves(node: py_trees.behaviour.Behaviour) -> list[Skill]:
    """The skills below ``node`` (itself included), in tick order."""
    return [n for n in node.iterate() if isinstance(n, Skill)]


class _RunDecorator(py_trees.decorators.Decorator):
    """A decorator that knows the run's context (clock, record, perception)."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, context: SkillContext):
        super().__init__(name=name, child=child)
        self.context = context
        self.progress: tuple[float, float, str] | None = None

    def event(self, kind: str, **fields) -> None:
        self.context.record.event(kind, node=self.name, **fields)


class Retry(_RunDecorator):
    """Try the child up to ``attempts`` times, asking its skills to replan between tries."""

    def __init__(self, name: str, child, context: SkillContext, attempts: int = 3):
        if attempts < 1:
            raise ValueError("Retry needs at least one attempt")
        super().__init__(name, child, context)
        self.attempts = int(attempts)
        self.failures = 0

    def initialise(self) -> None:
        self.failures = 0
        self.feedback_message = ""

    def update(self) -> Status:
        status = self.decorated.status
        if status != Status.FAILURE:
            return status
        self.failures += 1
        reason = _failure_reason(self.decorated)
        if self.failures >= self.attempts:
            self.feedback_message = f"failed {self.failures} of {self.attempts} attempts: {reason}"
            self.event("retry_exhausted", attempts=self.failures, reason=reason)
            return Status.FAILURE
        replanned = [s.name for s in leaves(self.decorated) if s.replan(reason)]
        self.feedback_message = f"attempt {self.failures + 1} of {self.attempts} after: {reason}"
        self.event("retry", attempt=self.failures + 1, of=self.attempts, reason=reason, replanned=replanned)
        return Status.RUNNING


class RefineBeforeGrasp(_RunDecorator):
    """Refresh the pose of ``vessel`` just before the grasp, then let the grasp run.

    ``tolerance_m``: a shift below this keeps the planned approach; up to ``bound_m``
    the approach is replanned for the new pose; beyond it the grasp fails (the object is
    not where the plan thinks it is). Without a perception hook the grasp runs as
    planned and the record says so. What is seen goes into the run's :class:`SceneBelief`
    (at ``belief_key``: the grasp's ``scene`` port) with source "perception".

    The hook ``context.perceive(vessel)`` returns the pose seen (4x4) or None, or a look
    in progress: an object with ``tick() -> "running"|"success"|"failure"`` and, once it
    succeeded, ``pose``. A look is ticked with the tree (it moves the camera over several
    periods); the grasp starts when it is done.
    """

    def __init__(
        self,
        name: str,
        child,
        context: SkillContext,
        vessel: str,
        tolerance_m: float = 0.002,
        bound_m: float = 0.05,
        belief_key: str = SCENE_KEY,
    ):
        super().__init__(name, child, context)
        self.vessel = vessel
        self.tolerance_m = float(tolerance_m)
        self.bound_m = float(bound_m)
        self.belief_key = belief_key
        self._bb = self.attach_blackboard_client(name=name)
        self._bb.register_key(key=belief_key, access=py_trees.common.Access.WRITE)
        self._verdict: Status | None = None
        self.shift_m: float | None = None
        self._look = None
        self._believed = None

    def initialise(self) -> None:
        self._verdict = None
        self.shift_m = None
        self._look = None
        if self.context.perception is None:
            self.feedback_message = "no perception: grasping at the planned pose"
            self.event("refine", vessel=self.vessel, outcome="skipped", reason="no perception hook")
            return
        self._believed = self._believed_pose()
        seen = self.context.perceive(self.vessel)
        if hasattr(seen, "tick"):  # a look that moves the camera over several ticks
            self._look = seen
            self.feedback_message = f"looking at {self.vessel} from close by"
            return
        self._judge(seen)

    def _judge(self, seen) -> None:
        """Compare what was seen with what the plan believes, and decide."""
        believed = self._believed
        if seen is None:
            self.feedback_message = f"{self.vessel} not seen from close by: grasping at the last known pose"
            self.event("refine", vessel=self.vessel, outcome="not_seen")
            return
        seen = np.asarray(seen, dtype=float)
        shift = float(np.linalg.norm(seen[:3, 3] - believed[:3, 3])) if believed is not None else 0.0
        self.shift_m = shift
        if shift > self.bound_m:
            self.feedback_message = f"{self.vessel} is {shift * 1000:.0f} mm from where the plan expects it (bound {self.bound_m * 1000:.0f} mm)"
            self.event("refine", vessel=self.vessel, outcome="out_of_bounds", shift_m=shift)
            self._verdict = Status.FAILURE
            return
        self._store_pose(seen)
        if shift <= self.tolerance_m:
            self.feedback_message = f"{self.vessel} where expected ({shift * 1000:.1f} mm)"
            self.event("refine", vessel=self.vessel, outcome="unchanged", shift_m=shift)
            return
        replanned = [s.name for s in leaves(self.decorated) if s.replan(f"{self.vessel} moved {shift * 1000:.1f} mm")]
        self.feedback_message = f"{self.vessel} moved {shift * 1000:.1f} mm: approach replanned"
        self.event(
            "refine",
            vessel=self.vessel,
            outcome="replanned" if replanned else "moved",
            shift_m=shift,
            replanned=replanned,
        )

    def tick(self):
        if self.status != Status.RUNNING:
            self.initialise()
        if self._look is not None:  # still looking: the grasp waits
            state = self._look.tick()
            if state == "running":
                self.status = Status.RUNNING
                yield self
                return
            look, self._look = self._look, None
            self._judge(getattr(look, "pose", None) if state == "success" else None)
        if self._verdict is not None:  # refused before the grasp started
            self.stop(self._verdict)
            self.status = self._verdict
            yield self
            return
        yield from self.decorated.tick()
        new_status = self.update()
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def update(self) -> Status:
        return self.decorated.status

    def _believed_pose(self):
        for skill in leaves(self.decorated):  # the pose the grasp was planned for
            planned = getattr(skill, "planned_pose", None)
            if planned is not None:
                return np.asarray(planned, dtype=float)
        return self.belief().pose(self.vessel)

    def belief(self) -> SceneBelief:
        """The run's belief (one from the layout when nothing put one on the blackboard yet)."""
        storage = py_trees.blackboard.Blackboard.storage
        found = storage.get(self.belief_key)
        if not isinstance(found, SceneBelief):
            found = SceneBelief.from_lab(self.context.lab, self.context.now())
            self._bb.set(self.belief_key, found, overwrite=True)
        return found

    def _store_pose(self, pose) -> None:
        self.belief().believe(self.vessel, pose, self.context.now(), "perception")


class RepeatUntil(_RunDecorator):
    """Run ``body`` then ``until`` (a sensing skill) until ``until`` succeeds.

    The child is built here: a memory Sequence of the body's nodes followed by ``until``.
    ``iteration`` (from 1) is on the blackboard at ``/loops/<name>/iteration`` for
    skills that adapt per round (a shrinking increment).
    """

    def __init__(
        self,
        name: str,
        body: list,
        until: py_trees.behaviour.Behaviour,
        context: SkillContext,
        max_iterations: int = 20,
    ):
        if max_iterations < 1:
            raise ValueError("RepeatUntil needs max_iterations >= 1")
        self.until = until
        self.body = list(body)
        child = py_trees.composites.Sequence(name=f"{name} round", memory=True, children=[*self.body, until])
        super().__init__(name, child, context)
        self.max_iterations = int(max_iterations)
        self.iteration = 0
        self._bb = self.attach_blackboard_client(name=name)
        self._key = f"/loops/{_key(name)}/iteration"
        self._bb.register_key(key=self._key, access=py_trees.common.Access.WRITE)

    def initialise(self) -> None:
        self._start_round(1)

    def _start_round(self, n: int) -> None:
        self.iteration = n
        self._bb.set(self._key, n, overwrite=True)
        self.progress = (n - 1, self.max_iterations, "rounds")
        self.feedback_message = f"round {n} of at most {self.max_iterations}"

    def update(self) -> Status:
        status = self.decorated.status
        if status == Status.SUCCESS:
            self.feedback_message = f"condition met after {self.iteration} round(s)"
            self.event("loop_done", iterations=self.iteration)
            return Status.SUCCESS
        if status != Status.FAILURE:
            return status
        if self.until.status != Status.FAILURE:  # something in the body failed: a real failure
            self.feedback_message = f"round {self.iteration} failed: {_failure_reason(self.decorated)}"
            return Status.FAILURE
        self.event("loop_round", iteration=self.iteration, condition="not met", reason=self.until.feedback_message)
        if self.iteration >= self.max_iterations:
            self.feedback_message = f"condition not met after {self.iteration} rounds (the most allowed)"
            self.event("loop_exhausted", iterations=self.iteration)
            return Status.FAILURE
        self._start_round(self.iteration + 1)
        return Status.RUNNING


class Timeout(_RunDecorator):
    """Fail the child when it runs longer than ``duration_s`` on the run clock.

    ``refresh`` (the skill's ``time_limit``) is asked again at each start, so an attempt
    whose motion was replanned longer gets the time it needs.
    """

    def __init__(self, name: str, child, context: SkillContext, duration_s: float, refresh=None):
        if not duration_s > 0:
            raise ValueError("Timeout needs a positive duration")
        super().__init__(name, child, context)
        self.duration_s = float(duration_s)
        self.refresh = refresh  # () -> seconds: a replanned motion may need longer than the planned one
        self.started_at = 0.0

    def initialise(self) -> None:
        self.started_at = self.context.now()
        self.feedback_message = ""
        if self.refresh is not None:
            limit = self.refresh()
            if limit is not None and limit > self.duration_s:
                self.duration_s = float(limit)

    def update(self) -> Status:
        status = self.decorated.status
        if status != Status.RUNNING:
            return status
        elapsed = self.context.now() - self.started_at
        if elapsed > self.duration_s:
            self.feedback_message = f"timed out after {elapsed:.1f} s (limit {self.duration_s:.1f} s)"
            self.event("timeout", limit_s=self.duration_s, elapsed_s=elapsed)
            return Status.FAILURE  # stop() interrupts the child, whose terminate() leaves hardware safe
        return Status.RUNNING


def _failure_reason(node: py_trees.behaviour.Behaviour) -> str:
    """The message of the deepest node on the path that failed (what a user needs to read).

    The path is followed down from ``node``: through a decorator to its child, through a
    composite to the child it was on (stale failures elsewhere, such as an observation
    whose "not yet" was accepted, are not the reason).
    """
    path = [node]
    current = node
    while True:
        child = _failed_child(current)
        if child is None:
            break
        path.append(child)
        current = child
    text = f"{node.name} failed"
    deepest = next((n for n in reversed(path) if n.feedback_message), None)
    if deepest is not None:
        text = f"{deepest.name}: {deepest.feedback_message}"
        for parent in reversed(path[: path.index(deepest)]):
            if isinstance(parent, RepeatUntil) and parent.until is deepest:
                return f"{parent.name}: {parent.feedback_message} (last: {deepest.feedback_message})"
            if isinstance(parent, Retry) and parent.status == Status.FAILURE:
                return f"{text} (failed {parent.failures} of {parent.attempts} attempts)"
    return text


def _failed_child(node):
    if isinstance(node, Skill):  # a skill with phases (chembt.bt.phases) says what its failed phase said
        return None
    decorated = getattr(node, "decorated", None)
    if decorated is not None:
        return decorated if decorated.status == Status.FAILURE else None
    current = getattr(node, "current_child", None)
    if current is not None and current.status == Status.FAILURE:
        return current
    failed = [c for c in getattr(node, "children", []) if c.status == Status.FAILURE]
    return failed[-1] if failed else None


def _key(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_") or "loop"
