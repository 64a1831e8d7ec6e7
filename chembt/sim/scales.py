"""Scales as real ones read: late, filtered, noisy and quantised.

Both models are fed the true load every simulation step (``push``) and answer a reading
at any time (``read``); neither ever sees anything but the load history.

* :class:`DelayedScale` (the IKA's built-in scale): the load ``delay_s`` late (about 3 s,
  the paper) plus sensor noise that grows with stirring (vibration), through a first-order
  filter (time constant ``filter_s``), quantised to 1 g. Stable while the filtered value moved less than
  one digit over the last second. Tare (START_90) zeroes on what the scale shows now —
  which, being late, is not yet what is on it.
* :class:`SettlingBalance` (the Sartorius): a short delay and a critically damped
  second-order response that settles to 0.01 g in about ``settle_s``; ``stable`` False
  while the response is still moving, as the balance blanks its unit. Tare and zero wait
  for a stable reading, as the real balance does.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


class _History:
    """The true load over time, to read it ``delay`` seconds late."""

    def __init__(self, delay_s: float, initial: float = 0.0):
        self.delay_s = delay_s
        self.samples: deque[tuple[float, float]] = deque([(-1e9, initial)])

    def push(self, t: float, load: float) -> None:
        self.samples.append((t, load))

    def at(self, t: float) -> float:
        """The load at t - delay, linear between samples (times only move forward)."""
        target = t - self.delay_s
        samples = self.samples
        while len(samples) > 2 and samples[1][0] <= target:
            samples.popleft()
        (t0, v0), (t1, v1) = samples[0], samples[1] if len(samples) > 1 else samples[0]
        if target <= t0 or t1 <= t0:
            return v0
        if target >= t1:
            return v1
        return v0 + (target - t0) / (t1 - t0) * (v1 - v0)


class DelayedScale:
    def __init__(
        self,
        delay_s: float,
        filter_s: float,
        noise_g: float,
        stir_noise_g_per_krpm: float,
        resolution_g: float = 1.0,
        capacity_g: float = 5000.0,
        rng: np.random.Generator | None = None,
        initial_load_g: float = 0.0,
    ):
        self.history = _History(delay_s, initial_load_g)
        self.filter_s = filter_s
        self.noise_g = noise_g
        self.stir_noise = stir_noise_g_per_krpm
        self.resolution_g = resolution_g
        self.capacity_g = capacity_g
        self.rng = rng or np.random.default_rng(0)
        self.filtered = initial_load_g
        self.offset = 0.0
        self.on = True
        self.stir_rpm = 0.0
        self._trail: deque[tuple[float, float]] = deque()
        self._t = 0.0

    def push(self, t: float, load_g: float, dt: float) -> None:
        self._t = t
        self.history.push(t, load_g)
        sensed = self.history.at(t) + self.rng.normal(0.0, self.noise_g + self.stir_noise * self.stir_rpm / 1000.0)
        a = 1.0 - math.exp(-dt / self.filter_s) if self.filter_s > 0 else 1.0
        self.filtered += a * (sensed - self.filtered)
        self._trail.append((t, self.filtered))
        while self._trail and self._trail[0][0] < t - 1.0:
            self._trail.popleft()

    def stable(self) -> bool:
        if not self._trail:
            return True
        values = [v for _, v in self._trail]
        return bool(max(values) - min(values) < self.resolution_g)

    def read(self) -> tuple[float, bool, str]:
        """(value g, stable, status) as the display would show it now."""
        gross = self.filtered
        if gross > self.capacity_g:
            return float(round(self.capacity_g / self.resolution_g) * self.resolution_g), False, "overload"
        value = gross - self.offset
        return float(round(value / self.resolution_g) * self.resolution_g), self.stable(), "ok"

    def tare(self) -> None:
        self.offset = self.filtered


class SettlingBalance:
    def __init__(
        self,
        delay_s: float,
        settle_s: float,
        noise_g: float,
        resolution_g: float = 0.01,
        capacity_g: float = 2200.0,
        rng: np.random.Generator | None = None,
        initial_load_g: float = 0.0,
    ):
        self.history = _History(delay_s, initial_load_g)
        # critically damped: the error after a step is (1 + w t) e^(-w t); 1e-4 relative at settle_s
        self.omega = 11.6 / settle_s
        self.noise_g = noise_g
        self.resolution_g = resolution_g
        self.capacity_g = capacity_g
        self.rng = rng or np.random.default_rng(0)
        self.x = initial_load_g
        self.v = 0.0
        self.offset = 0.0
        self._pending: str | None = None
        self._trail: deque[tuple[float, float]] = deque()

    def push(self, t: float, load_g: float, dt: float) -> None:
        self.history.push(t, load_g)
        target = self.history.at(t)
        w = self.omega
        steps = max(1, int(math.ceil(dt * w / 0.2)))
        h = dt / steps
        for _ in range(steps):  # semi-implicit Euler, stable for w h <= 0.2
            self.v += h * (w * w * (target - self.x) - 2.0 * w * self.v)
            self.x += h * self.v
        self._trail.append((t, self.x))
        while self._trail and self._trail[0][0] < t - 0.4:
            self._trail.popleft()
        if self._pending and self.stable():
            if self._pending == "tare":
                self.offset = self.x
            else:
                self.offset = self.x  # zero: the same arithmetic within the zero range
            self._pending = None

    def stable(self) -> bool:
        values = [v for _, v in self._trail]
        return bool(values) and bool(max(values) - min(values) < 0.5 * self.resolution_g)

    def read(self) -> tuple[float, bool, str]:
        gross = self.x + self.rng.normal(0.0, self.noise_g)
        if gross > self.capacity_g:
            return float(self.capacity_g), False, "overload"
        value = round((gross - self.offset) / self.resolution_g) * self.resolution_g
        return float(value), self.stable(), "ok"

    def tare(self) -> None:
        self._pending = "tare"

    def zero(self) -> None:
        self._pending = "zero"
