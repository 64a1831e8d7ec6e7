"""The one trajectory type that the simulated and the real arm both follow.

A trajectory is joint positions sampled at a fixed period ``dt`` (the control rate), with
the velocities that go with them. The planner produces it (a path timed by Ruckig along
its arc length), the backends follow it sample by sample, and the dump format of
tools/bench_constrained.py is its JSON.

The helpers that make and reuse paths live here too, once: :func:`joint_line` (the straight
joint-space segment of approaches and lifts), :func:`reversed_trajectory` (a retreat along
an approach, a motion planned one way reused the other) and :func:`thinned_path` (the
states of a dense path worth a collision check).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Trajectory:
    joint_names: list[str]
    dt: float
    positions: np.ndarray  # (N, n) rad
    velocities: np.ndarray | None = None  # (N, n) rad/s; derived by differences when absent
    meta: dict = field(default_factory=dict)  # e.g. {"constrained": True, "link": "...", "tolerance_rad": 0.1}

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=float)
        if self.positions.ndim != 2 or self.positions.shape[1] != len(self.joint_names):
            raise ValueError(f"positions must be (N, {len(self.joint_names)}), got {self.positions.shape}")
        if self.dt <= 0:
            raise ValueError("dt must be positive")
        if self.velocities is None:
            self.velocities = (
                np.gradient(self.positions, self.dt, axis=0)
                if len(self.positions) > 1
                else np.zeros_like(self.positions)
            )
        else:
            self.velocities = np.asarray(self.velocities, dtype=float)

    @property
    def duration(self) -> float:
        return (len(self.positions) - 1) * self.dt

    def __len__(self) -> int:
        return len(self.positions)

    def sample(self, t: float) -> np.ndarray:
        """Joint positions at time t (clamped to the ends), linear between samples."""
        if t <= 0:
            return self.positions[0].copy()
        if t >= self.duration:
            return self.positions[-1].copy()
        k = t / self.dt
        i = int(k)
        a = k - i
        return (1 - a) * self.positions[i] + a * self.positions[i + 1]

    def to_json(self) -> dict:
        return {
            "joint_names": list(self.joint_names),
            "dt": self.dt,
            "positions": np.round(self.positions, 9).tolist(),
            "velocities": np.round(self.velocities, 9).tolist(),
            "meta": self.meta,
        }

    @classmethod
    def from_json(cls, data: dict) -> Trajectory:
        return cls(
            joint_names=list(data["joint_names"]),
            dt=float(data["dt"]),
            positions=np.asarray(data["positions"], dtype=float),
            velocities=np.asarray(data["velocities"], dtype=float) if data.get("velocities") is not None else None,
            meta=dict(data.get("meta", {})),
        )


def reversed_trajectory(trajectory: Trajectory) -> Trajectory:
    """The same path run backwards with the same timing: positions reversed, velocities negated
    (meta ``reversed`` toggles, so reversing twice gives the original back)."""
    return Trajectory(
        list(trajectory.joint_names),
        trajectory.dt,
        trajectory.positions[::-1].copy(),
        -np.asarray(trajectory.velocities)[::-1].copy(),
        dict(trajectory.meta, reversed=not trajectory.meta.get("reversed", False)),
    )


def joint_line(q_a, q_b, step_rad: float = 0.01) -> np.ndarray:
    """States on the straight joint-space segment from q_a to q_b, no joint moving more than
    ``step_rad`` between two (for short approaches and lifts)."""
    q_a, q_b = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
    n = max(2, int(np.ceil(np.max(np.abs(q_b - q_a)) / step_rad)) + 1)
    return np.linspace(q_a, q_b, n)


def thinned_path(path, max_step: float = 0.03) -> np.ndarray:
    """States of a dense path no more than ``max_step`` rad apart (the ends always kept)."""
    path = np.asarray(path)
    if len(path) <= 2:
        return path
    # a timed trajectory is sampled at 1 kHz: thin it first (10 ms moves well under max_step)
    stride = max(1, len(path) // 2000)
    thin = np.vstack([path[::stride], path[-1:]])
    keep = [0]
    last = thin[0]
    for i in range(1, len(thin)):
        if np.abs(thin[i] - last).max() >= max_step:
            keep.append(i)
            last = thin[i]
    if keep[-1] != len(thin) - 1:
        keep.append(len(thin) - 1)
    return thin[keep]
