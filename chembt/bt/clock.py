"""The run's clocks: what one control period costs on the simulator and on real hardware.

The executive ticks the tree once a control period and then hands the period to a
clock. A :class:`SimClock` steps the backend at once (a three-minute stir costs the
simulator's steps, not three minutes); a :class:`WallClock` steps the backend and then
paces the loop to real time, as real hardware needs. Time itself is the backend's
(``backend.clock``: the simulator's integrated time, or the wall time since the run
started), so skills, device readings and the record share one time base.
"""

from __future__ import annotations

import time

from chembt.capabilities import Clock


class RunClock(Clock):
    """Advances a backend by one control period at a time."""

    simulated: bool = True

    def __init__(self, backend) -> None:
        self.backend = backend
        self.ticks = 0

    def now(self) -> float:
        return self.backend.clock.now()

    def advance(self, dt: float) -> None:
        raise NotImplementedError


class SimClock(RunClock):
    """Simulated time: each period steps the backend by ``dt``, as fast as it computes."""

    simulated = True

    def advance(self, dt: float) -> None:
        self.backend.step(dt)
        self.ticks += 1


class WallClock(RunClock):
    """Real time: steps the backend, then waits out the rest of the period.

    Overruns are counted (``overruns``) and not made up for: a late loop starts its next
    period from now and never bursts.
    """

    simulated = False

    def __init__(self, backend) -> None:
        super().__init__(backend)
        self._deadline = time.monotonic()
        self.overruns = 0

    def advance(self, dt: float) -> None:
        self.backend.step(dt)
        self.ticks += 1
        self._deadline += dt
        remaining = self._deadline - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)  # real hardware: pacing to wall time is the point
        else:
            self.overruns += 1
            self._deadline = time.monotonic()


def clock_for(backend) -> RunClock:
    """The clock a backend wants: simulated unless the backend says it runs in real time."""
    return WallClock(backend) if getattr(backend, "real_time", False) else SimClock(backend)
