"""The in-hand camera: pybullet's TinyRenderer with the layout's pinhole intrinsics.

The projection matrix is the OpenGL equivalent of K (so a point projects to the pixel
OpenCV would put it at), the view is the camera's pose from the arm's joint states and the
hand-eye mount. Before each frame the vessels' contents are drawn as what a camera would
see: a liquid clear while everything is dissolved (the dark plate shows through) and milky
in proportion to the solid in suspension, white bubbles on the surface while stirring, and
lighting that varies per seed and flickers per frame, plus sensor noise.
"""

from __future__ import annotations

import math

import numpy as np

CLEAR_RGB = np.array([0.17, 0.19, 0.23])
TURBID_RGB = np.array([0.91, 0.91, 0.89])
DRY_SOLID_RGB = np.array([0.94, 0.94, 0.93])
TURBIDITY_K = 6.0  # opacity = 1 - exp(-K sqrt(suspended g / mL))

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


def view_matrix(T_world_camera: np.ndarray) -> np.ndarray:
    """OpenGL view matrix of a camera whose pose (OpenCV axes) in the world is given."""
    return np.linalg.inv(T_world_camera @ GL_FROM_CV)


def opacity(solid_g: float, liquid_ml: float, suspension: float) -> float:
    """How milky the contents look: 0 clear, 1 opaque white."""
    if solid_g <= 1e-6:
        return 0.0
    if liquid_ml <= 1e-6:
        return 1.0
    concentration = suspension * solid_g / liquid_ml
    return float(1.0 - math.exp(-TURBIDITY_K * math.sqrt(concentration)))


def contents_rgba(solid_g: float, liquid_ml: float, suspension: float) -> list[float]:
    if liquid_ml <= 1e-6 and solid_g > 0:
        rgb = DRY_SOLID_RGB
    else:
        a = opacity(solid_g, liquid_ml, suspension)
        rgb = (1.0 - a) * CLEAR_RGB + a * TURBID_RGB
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
