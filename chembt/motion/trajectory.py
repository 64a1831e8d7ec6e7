"""The one trajectory type that the simulated and the real arm both follow.

A trajectory is joint positions sampled at a fixed period ``dt`` (the control rate), with
the velocities that go with them. The planner produces it (a path timed by Ruckig along
its arc length), the backends follow it sample by sample, and the dump format of
tools/bench_constrained.py is its JSON.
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
            self.velocities = np.gradient(self.positions, self.dt, axis=0) if len(self.positions) > 1 else np.zeros_like(self.positions)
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
    def from_json(cls, data: dict) -> "Trajectory":
        return cls(
            joint_names=list(data["joint_names"]),
            dt=float(data["dt"]),
            positions=np.asarray(data["positions"], dtype=float),
            velocities=np.asarray(data["velocities"], dtype=float) if data.get("velocities") is not None else None,
            meta=dict(data.get("meta", {})),
        )
