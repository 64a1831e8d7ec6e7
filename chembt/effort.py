"""Planning effort, counted in nominal seconds, so that a seed plans the same way on any load.

Why: every planning budget used to be wall time. Two runs sharing the cores then each got
half the search, and a run could end differently twice (a motion query given up, the solid
weighed by its pour instead of on the balance). Now the planners charge the work they do
(:func:`charge`): each collision query, each state a motion planner checks, each evaluation of the upright constraint,
each IK iteration, each Fast Downward call by its size (the problem's atoms, the translated task's
size, the states its search evaluated: a 35 000-atom problem takes seconds to translate, a 500-atom
one a tenth of one). A unit costs what it costs on the reference machine (``COST_S``, measured in
CPU time there with tools/calibrate_effort.py), so a budget keeps its meaning ("about this many seconds of
planning on a quiet 2-core machine") but is spent by the same work on any machine and any
load: the same seed gives the same plan.

The meter is per thread (one plan runs on one thread; PRM*'s solution thread charges its
own). :class:`Budget` reads it; it also carries the one wall-clock limit left, a generous
*safety stop* (``SAFETY_FACTOR`` times the budget plus ``SAFETY_S``), which only ends a
search that the machine cannot carry at all and is reported as such, never as "no plan".
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

COST_S = {
    "collision": 5.0e-5,  # one collision query of the arm (and a held vessel) against the scene (python-fcl)
    "check": 4.0e-5,  # a motion planner's state validity check beside its collision query (OMPL's search, limits, tilt)
    "constraint": 6.0e-6,  # one evaluation of the upright constraint or its Jacobian (forward kinematics)
    "ik": 3.5e-5,  # one IK iteration (pose and Jacobian, damped least-squares step)
    "timing": 2.0e-6,  # one control-rate (1 kHz) sample of a trajectory timed by Ruckig
    "instance": 5.0e-6,  # one stream instance the focused planner considers (optimistic instantiation)
    "fd_call": 0.095,  # one Fast Downward call: starting the translator and the search binary
    "fd_atom": 2.0e-5,  # one atom of the problem given to Fast Downward (read, normalised, instantiated)
    "fd_task": 3.0e-5,  # one unit of the translated task's size (the translator's "task size": grounding, output)
    "fd_state": 5.0e-5,  # one state Fast Downward's search evaluated
}
"""Nominal CPU seconds of one unit of work on the reference machine (2 cores, Python 3.11);
see tools/calibrate_effort.py. Lower than the full cost of the loop around a unit (a
planner's own bookkeeping is not charged), so a nominal second buys at least as much search
as a quiet wall-clock second did. Fast Downward's (2026-12-21, 5f4736c + this change, seed 0,
46 calls of 200-17 000 atoms, load about 3): fd_call 0.094, fd_atom 1.9e-5, fd_task 3.0e-5,
median error 11 %; on the old long-bench clearing loop's 87 calls (500-80 000 atoms, 244 s of
CPU) these charge 167 s, a flat 0.15 s a call charged 14 s. fd_state is the earlier calibration's
(those calls' searches evaluate 1-160 states: too few to tell)."""

SAFETY_FACTOR, SAFETY_S = 10.0, 30.0
"""The wall-clock safety stop of a budget of B nominal seconds: SAFETY_FACTOR * B + SAFETY_S."""

_local = threading.local()
_NS = 1_000_000_000


# charge() runs per collision query and constraint evaluation: its costs are rounded once, here
_COST_NS = {kind: round(cost * _NS) for kind, cost in COST_S.items()}


def charge(kind: str, count: int = 1) -> None:
    """Add ``count`` units of ``kind`` (a key of COST_S) to this thread's meter.

    The meter counts whole nanoseconds (an int): a float sum would round differently after a
    different history, and a budget could then end one check earlier or later."""
    try:
        _local.ns += _COST_NS[kind] * int(count)
    except AttributeError:  # this thread's first charge
        _local.ns = _COST_NS[kind] * int(count)


@contextmanager
def uncharged() -> Iterator[None]:
    """Work that is not a search's own (the arm's reach, computed once per machine and cached): what it
    charges on this thread is taken back when the block ends, so a plan's budget is spent the same
    whether a cache was warm or cold. Budgets made inside the block see its charges as usual."""
    before = spent_ns()
    try:
        yield
    finally:
        _local.ns = before


def spent_ns() -> int:
    """Nominal nanoseconds charged on this thread so far (only differences mean anything)."""
    return getattr(_local, "ns", 0)


def spent() -> float:
    """Nominal seconds charged on this thread so far, for reports (compare budgets with :class:`Budget`)."""
    return spent_ns() / _NS


class SafetyStop(Exception):
    """Raised by :meth:`Budget.check_safety` when the wall-clock safety stop was reached."""


class Budget:
    """``seconds`` of nominal effort from now, with a wall-clock safety stop behind them."""

    def __init__(self, seconds: float):
        self.seconds = float(seconds)
        self.limit_ns = round(self.seconds * _NS)
        self.start_ns = spent_ns()
        self.wall_start = time.perf_counter()
        self.wall_limit = SAFETY_FACTOR * max(self.seconds, 0.0) + SAFETY_S
        self.safety_stopped = False

    def used_ns(self) -> int:
        return spent_ns() - self.start_ns

    def used(self) -> float:
        """Nominal seconds spent since the budget began."""
        return self.used_ns() / _NS

    def left(self) -> float:
        """Nominal seconds left (negative once overspent)."""
        return (self.limit_ns - self.used_ns()) / _NS

    def share(self, parts: int) -> Budget:
        """A budget of an equal part of what is left, for one of ``parts`` tries in turn."""
        return Budget(max(self.limit_ns - self.used_ns(), 0) / _NS / max(parts, 1))

    def wall_s(self) -> float:
        return time.perf_counter() - self.wall_start

    def exhausted(self) -> bool:
        """The nominal budget is spent, or (the error path) the wall-clock safety stop was reached."""
        if self.used_ns() >= self.limit_ns:
            return True
        if self.wall_s() > self.wall_limit:
            self.safety_stopped = True
            return True
        return False

    def safety_message(self) -> str:
        return (
            f"wall-clock safety stop after {self.wall_s():.0f} s (a budget of {self.seconds:.1f} s of effort; "
            f"the machine is far slower than the reference or overloaded)"
        )
