"""The data that flows between a lab's parts and the code that drives them: readings, joint
states, images, the run's clock, and the report of a stop command that failed.

Plain data only (numpy, no drivers, no simulator), so drivers, emulators, the simulator,
the executive and skills can all import it without importing each other.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

EventSink = Callable[[dict], None]


@dataclass(frozen=True)
class Reading:
    """One reading from a device as the device reports it.

    ``stable`` is the device's own stability flag (a balance settling says False);
    ``status`` is "ok" or the device's state word ("overload", "underload", "error").
    ``stamp`` is the run clock's time at which the reading arrived.
    """

    value: float
    unit: str
    stable: bool = True
    stamp: float = 0.0
    status: str = "ok"


@dataclass(frozen=True)
class JointState:
    names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    stamp: float


@dataclass(frozen=True)
class Image:
    """A camera frame: RGB uint8 (H, W, 3) and when it was taken.

    A frame of a region of interest (``Camera.capture_region``) says where its
    top-left pixel lies in the full frame (``origin``, x then y).
    """

    rgb: np.ndarray
    stamp: float
    origin: tuple[int, int] = (0, 0)


@dataclass(frozen=True)
class CameraIntrinsics:
    width: int
    height: int
    K: np.ndarray  # 3x3
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))


class TimedTrajectory(Protocol):
    """What an arm follows (chembt.motion.trajectory.Trajectory is one): joint positions and
    velocities every ``dt`` seconds. Named here so that this package needs nothing of the planner."""

    joint_names: list[str]
    dt: float
    positions: np.ndarray
    velocities: np.ndarray
    meta: dict

    @property
    def duration(self) -> float: ...

    def sample(self, t: float) -> np.ndarray: ...

    def __len__(self) -> int: ...


class Clock(abc.ABC):
    """The run's time. Simulated clocks advance when the simulator steps; wall clocks don't wait."""

    @abc.abstractmethod
    def now(self) -> float:
        """Seconds since the run started."""


class WallClock(Clock):
    """Seconds since the clock was made, on the monotonic wall clock (the real bench's run clock)."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0


@dataclass(frozen=True)
class StopFailure:
    """A stop command that failed on an abort: the part may still be on.

    ``what`` is what it may still be doing ("heating", "stirring", "moving"); ``label`` what
    it is ("hotplate", "arm", "servo"); ``error`` the stop command's error. ``str()`` is the
    line the command line prints.
    """

    label: str
    device_id: str
    what: str
    error: str
    port: str | None = None

    def __str__(self) -> str:
        where = f" (port {self.port})" if self.port else ""
        return f"{self.label} {self.device_id}{where} may still be {self.what}: stop command failed: {self.error}"

    def as_json(self) -> dict:
        return {
            "label": self.label,
            "device": self.device_id,
            "port": self.port,
            "what": self.what,
            "error": self.error,
        }


def clip_region(x0: int, y0: int, x1: int, y1: int, width: int, height: int) -> tuple[int, int, int, int]:
    """A pixel region clipped to a width x height frame; an empty one is an error (the caller asked outside it)."""
    x0, y0 = max(int(x0), 0), max(int(y0), 0)
    x1, y1 = min(int(x1), width), min(int(y1), height)
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"camera: the region ({x0}, {y0})-({x1}, {y1}) lies outside the {width}x{height} frame")
    return x0, y0, x1, y1
