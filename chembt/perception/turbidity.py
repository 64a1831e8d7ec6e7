"""Turbidity of a dish's contents from a camera image, and when a solute has dissolved.

As in the paper (after HeinSight, Shiri et al. 2021): find the Petri dish as the largest
circle of a Hough transform, take the square region around it, blur it 3x3 (Gaussian),
and use the mean of the HSV V channel as the turbidity: suspended solid scatters light
and looks bright; a clear solution shows the dark plate under it. The decision is the
paper's, not HeinSight's reference-region one: after stirring, compare successive
observations; "dissolved" once the relative change falls below a threshold (adding water
to a clear solution changes nothing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from chembt.errors import InputError


@dataclass(frozen=True)
class Circle:
    x: float
    y: float
    radius: float


@dataclass(frozen=True)
class TurbidityMeasurement:
    """One image's turbidity: mean V (0-255) over the square around the dish."""

    value: float
    circle: Circle
    roi: tuple[int, int, int, int]  # x0, y0, x1, y1 (pixels, exclusive ends)
    inner_value: float  # mean V inside the dish's circle only (less background)
    stamp: float = 0.0


def _as_bgr(rgb: np.ndarray) -> np.ndarray:
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
        raise InputError(f"turbidity: expected an RGB uint8 image (H, W, 3), got {image.dtype} {image.shape}")
    return cv2.cvtColor(np.ascontiguousarray(image[:, :, :3]), cv2.COLOR_RGB2BGR)


def detect_dish(rgb: np.ndarray, min_radius_px: int | None = None, max_radius_px: int | None = None) -> Circle | None:
    """The largest circle the Hough transform finds (OpenCV's tutorial settings), or None.

    ``min_radius_px``/``max_radius_px`` bound the radius from the dish's expected size in
    the image (from the camera's distance and intrinsics) when the caller knows it.
    """
    bgr = _as_bgr(rgb)
    gray = cv2.medianBlur(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), 5)
    h, w = gray.shape
    lo = int(min_radius_px) if min_radius_px else max(8, min(h, w) // 12)
    hi = int(max_radius_px) if max_radius_px else min(h, w) // 2
    best: Circle | None = None
    for param2 in (30, 22, 15):  # relax the accumulator threshold on low-contrast images
        circles = cv2.HoughCircles(
            gray, cv2.HOUGH_GRADIENT, dp=1, minDist=float(h), param1=50, param2=param2, minRadius=lo, maxRadius=hi
        )
        if circles is not None and len(circles[0]):
            x, y, r = max(circles[0], key=lambda c: c[2])
            best = Circle(float(x), float(y), float(r))
            break
    return best


def square_around(circle: Circle, shape: tuple[int, ...]) -> tuple[int, int, int, int]:
    """The square containing the dish, clipped to the image."""
    h, w = shape[:2]
    x0 = max(int(math.floor(circle.x - circle.radius)), 0)
    y0 = max(int(math.floor(circle.y - circle.radius)), 0)
    x1 = min(int(math.ceil(circle.x + circle.radius)) + 1, w)
    y1 = min(int(math.ceil(circle.y + circle.radius)) + 1, h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        raise InputError(f"turbidity: the dish at ({circle.x:.0f}, {circle.y:.0f}) px lies outside the {w}x{h} image")
    return x0, y0, x1, y1


def measure_turbidity(
    rgb: np.ndarray,
    circle: Circle | None = None,
    stamp: float = 0.0,
    min_radius_px: int | None = None,
    max_radius_px: int | None = None,
) -> TurbidityMeasurement:
    """Turbidity of the dish in ``rgb``; raises InputError when no dish is found."""
    if circle is None:
        circle = detect_dish(rgb, min_radius_px, max_radius_px)
        if circle is None:
            raise InputError("turbidity: no dish found in the image (no circle from the Hough transform)")
    bgr = _as_bgr(rgb)
    x0, y0, x1, y1 = square_around(circle, bgr.shape)
    region = cv2.GaussianBlur(bgr[y0:y1, x0:x1], (3, 3), 0)
    v = cv2.cvtColor(region, cv2.COLOR_BGR2HSV)[:, :, 2].astype(np.float64)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    inside = (xx - circle.x) ** 2 + (yy - circle.y) ** 2 <= (0.85 * circle.radius) ** 2
    inner = float(v[inside].mean()) if inside.any() else float(v.mean())
    return TurbidityMeasurement(float(v.mean()), circle, (x0, y0, x1, y1), inner, stamp)


@dataclass
class DissolutionMonitor:
    """Decides "dissolved" from successive turbidity observations taken after stirring.

    ``threshold`` is the relative change |T_k - T_(k-1)| / T_(k-1) below which the
    solution has stopped changing. An observation is compared with the previous one
    only; ``min_observations`` guards against deciding on the first.
    """

    threshold: float = 0.02
    min_observations: int = 2
    history: list[float] = field(default_factory=list)

    def observe(self, value: float) -> bool:
        if not math.isfinite(value):
            raise InputError(f"turbidity: not a number ({value!r})")
        self.history.append(float(value))
        return self.dissolved

    @property
    def relative_change(self) -> float | None:
        if len(self.history) < 2:
            return None
        previous, current = self.history[-2], self.history[-1]
        return abs(current - previous) / max(abs(previous), 1e-9)

    @property
    def dissolved(self) -> bool:
        change = self.relative_change
        return len(self.history) >= self.min_observations and change is not None and change < self.threshold
