"""The in-hand camera: pybullet's TinyRenderer with the layout's pinhole intrinsics.

The projection matrix is the OpenGL equivalent of K (so a point projects to the pixel
OpenCV would put it at), the view is the camera's pose from the arm's joint states and the
hand-eye mount. Before each frame the vessels' contents are drawn as what a camera would
see: a liquid clear while everything is dissolved (the dark plate shows through) and milky
with the solid it can see (:func:`opacity`), white bubbles on the surface while stirring, and
lighting that varies per seed and flickers per frame, plus sensor noise.
"""

from __future__ import annotations

import math

import numpy as np

CLEAR_RGB = np.array([0.17, 0.19, 0.23])
TURBID_RGB = np.array([0.91, 0.91, 0.89])
DRY_SOLID_RGB = np.array([0.94, 0.94, 0.93])
EXTINCTION_CM2_PER_G = 75.0  # nominal; drawn per seed in chembt.sim.parameters (30-120)

GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV camera (z forward, y down) -> OpenGL (z back, y up)


def projection_matrix(K: np.ndarray, width: int, height: int, near: float, far: float) -> np.ndarray:
    """OpenGL projection reproducing the pinhole K (pixel rows counted from the top)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * fx / width
    P[1, 1] = 2.0 * fy / height
    P[0, 2] = 1.0 - 2.0 * cx / width
    P[1, 2] = 2.0 * cy / height - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P


TINY_RENDERER_ROW_SHIFT = 1.0
"""Rendered rows the TinyRenderer's image sits high by (its flip of OpenGL's bottom-up rows): a box edge swept
over 16 sub-pixel places came out -1.06 px at 1 rendered pixel per image pixel, -0.56 at 2 and -0.31 at 4, its
columns right; without the shift a camera's own K put every corner half an image pixel off."""


def region_projection(
    K: np.ndarray, x0: int, y0: int, width: int, height: int, near: float, far: float, supersample: int
) -> np.ndarray:
    """The OpenGL projection that renders the pixels [x0, x0 + width) x [y0, y0 + height) of K's frame.

    ``supersample`` times larger, to be averaged down: a real sensor integrates light over each
    pixel, the TinyRenderer samples its centre (aliased edges would put AprilTag corners off by up
    to half a pixel). Pixel centres map as u' = s u + (s-1)/2, rows then moved down by
    :data:`TINY_RENDERER_ROW_SHIFT`.
    """
    s = supersample
    K_big = K.copy()
    K_big[0, 2] -= x0
    K_big[1, 2] -= y0
    K_big[:2, :] *= s
    K_big[0, 2] += (s - 1) / 2.0
    K_big[1, 2] += (s - 1) / 2.0 + TINY_RENDERER_ROW_SHIFT
    return projection_matrix(K_big, width * s, height * s, near, far)


def view_matrix(T_world_camera: np.ndarray) -> np.ndarray:
    """OpenGL view matrix of a camera whose pose (OpenCV axes) in the world is given."""
    return np.linalg.inv(T_world_camera @ GL_FROM_CV)


def opacity(
    seen_g: float, area_cm2: float, extinction_cm2_per_g: float = EXTINCTION_CM2_PER_G, floor_g: float = 0.0
) -> float:
    """How milky the contents look from above: 0 clear, 1 opaque white.

    Beer-Lambert over the column the camera looks down: the optical depth is the crystals' projected
    area per dish area, extinction x (solid seen above the detection floor) / area, where a crystal of
    size d and density rho has extinction 1.5 Q / (rho d) with Q ~ 2. Linear at zero (a finite slope:
    a milligram over the floor is a milligram's worth, not the square root's infinite slope) and
    nothing at all under ``floor_g`` (a few crystals are not seen). Adding water does not dilute it:
    the column holds the same crystals, only dissolving clears it.
    """
    excess = seen_g - floor_g
    if excess <= 0 or area_cm2 <= 0:
        return 0.0
    return float(1.0 - math.exp(-extinction_cm2_per_g * excess / area_cm2))


def contents_rgba(opacity_: float, dry: bool = False) -> list[float]:
    """The contents' colour: a dry solid's white, or the liquid between clear and milky by ``opacity_``."""
    rgb = DRY_SOLID_RGB if dry else (1.0 - opacity_) * CLEAR_RGB + opacity_ * TURBID_RGB
    return [float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0]


def bubble_points(
    rng: np.random.Generator, T_vessel: np.ndarray, surface_z: float, radius: float, rpm: float, count: int
) -> np.ndarray | None:
    """Where stirring bubbles show on the surface this frame (more at higher speed)."""
    if rpm < 100 or surface_z <= 0:
        return None
    n = int(round(count * min(1.0, rpm / 800.0)))
    if n == 0:
        return None
    r = 0.85 * radius * np.sqrt(rng.uniform(size=n))
    a = rng.uniform(0, 2 * math.pi, size=n)
    local = np.stack([r * np.cos(a), r * np.sin(a), np.full(n, surface_z + 0.0008), np.ones(n)], axis=1)
    return (T_vessel @ local.T).T[:, :3]


def add_sensor_noise(rgb: np.ndarray, rng: np.random.Generator, flicker: float, noise_dn: float) -> np.ndarray:
    gain = 1.0 + rng.normal(0.0, flicker)
    noisy = rgb.astype(np.float32) * gain + rng.normal(0.0, noise_dn, size=rgb.shape).astype(np.float32)
    return np.clip(noisy, 0, 255).astype(np.uint8)
