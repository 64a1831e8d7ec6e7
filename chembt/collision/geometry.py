"""The robot's collision geometry: one capsule or box per link, derived from its meshes.

For every link of the generated URDF (the same file pybullet loads), the vertices of its
collision mesh (pybullet_data's ``meshes/collision/*.obj``, placed by the collision origin)
are enclosed by the smallest of these candidates:

* a capsule along each of the three principal axes of the vertices and each of the link's
  own axes (radius: the smallest enclosing circle of the vertices projected across the axis,
  by Badoiu-Clarkson iterations; the end caps as short as still enclosing every vertex);
* the link-aligned bounding box and the principal-axes bounding box.

Links whose collision shape is a URDF box (panda8's servo) keep that box. Every vertex lies
inside its shape, so the shapes are conservative: they find a collision wherever
pybullet's convex hulls of the same meshes do (up to the hull's faces between vertices,
which the enclosing shapes cover except where a face bulges past a capsule's end cap),
and also some where the real links are a few millimetres apart. fcl tests capsules and
boxes in about a microsecond.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from lxml import etree


@dataclass(frozen=True)
class Shape:
    """A primitive in a link's frame: kind "capsule" (radius, length), "box" (x, y, z) or "cylinder" (radius, length)."""

    link: str
    kind: str
    dims: tuple
    T_link_shape: np.ndarray  # 4x4; capsule and cylinder axes along the shape's z

    @property
    def volume(self) -> float:
        if self.kind == "box":
            return float(np.prod(self.dims))
        r, length = self.dims
        if self.kind == "capsule":
            return float(np.pi * r * r * length + 4.0 / 3.0 * np.pi * r**3)
        return float(np.pi * r * r * length)

    @property
    def half_extents(self) -> np.ndarray:
        """Half sizes of the shape's own bounding box, in its frame."""
        if self.kind == "box":
            return np.asarray(self.dims, dtype=float) / 2
        r, length = self.dims
        if self.kind == "capsule":
            return np.array([r, r, length / 2 + r])
        return np.array([r, r, length / 2])


def _rpy_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _origin(element) -> np.ndarray:
    T = np.eye(4)
    origin = element.find("origin") if element is not None else None
    if origin is not None:
        T[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
        T[:3, :3] = _rpy_matrix([float(v) for v in origin.get("rpy", "0 0 0").split()])
    return T


def load_obj_vertices(path: str | Path) -> np.ndarray:
    """The vertices (N, 3) of a Wavefront .obj file."""
    vertices = []
    with open(path) as handle:
        for line in handle:
            if line.startswith("v "):
                vertices.append([float(v) for v in line.split()[1:4]])
    if not vertices:
        raise ValueError(f"{path}: no vertices")
    return np.asarray(vertices)


def _enclosing_circle(points: np.ndarray, iterations: int = 200) -> tuple[np.ndarray, float]:
    """Approximate smallest enclosing circle (Badoiu-Clarkson), then the exact radius for that centre."""
    centre = (points.min(0) + points.max(0)) / 2
    for i in range(1, iterations + 1):
        far = points[np.argmax(np.sum((points - centre) ** 2, axis=1))]
        centre = centre + (far - centre) / (i + 1)
    radius = float(np.sqrt(np.max(np.sum((points - centre) ** 2, axis=1))))
    return centre, radius


def _frame_with_z(axis: np.ndarray) -> np.ndarray:
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def fit_capsule(vertices: np.ndarray, axis: np.ndarray) -> tuple[float, float, np.ndarray]:
    """The capsule along ``axis`` enclosing every vertex: (radius, length, T_frame_capsule)."""
    R = _frame_with_z(axis)
    local = vertices @ R
    centre_xy, radius = _enclosing_circle(local[:, :2])
    d2 = np.sum((local[:, :2] - centre_xy) ** 2, axis=1)
    reach = np.sqrt(np.maximum(radius * radius - d2, 0.0))
    top = float(np.max(local[:, 2] - reach))
    bottom = float(np.min(local[:, 2] + reach))
    if top < bottom:
        top = bottom = (top + bottom) / 2
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = R @ np.array([centre_xy[0], centre_xy[1], (top + bottom) / 2])
    return radius, top - bottom, T


def fit_box(vertices: np.ndarray, R: np.ndarray) -> tuple[tuple, np.ndarray]:
    """The box with axes R enclosing every vertex: (sizes, T_frame_box)."""
    local = vertices @ R
    lo, hi = local.min(0), local.max(0)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = R @ ((lo + hi) / 2)
    return tuple(float(v) for v in hi - lo), T


def enclosing_shape(link: str, vertices: np.ndarray) -> Shape:
    """The smallest-volume capsule or box (of the candidates above) enclosing the vertices."""
    centred = vertices - vertices.mean(0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    pca = axes.T
    if np.linalg.det(pca) < 0:
        pca[:, 2] *= -1
    candidates = []
    for axis in list(pca.T) + list(np.eye(3)):
        radius, length, T = fit_capsule(vertices, axis)
        candidates.append(Shape(link, "capsule", (radius, length), T))
    for R in (np.eye(3), pca):
        size, T = fit_box(vertices, R)
        candidates.append(Shape(link, "box", size, T))
    return min(candidates, key=lambda s: s.volume)


@lru_cache(maxsize=8)
def robot_shapes(urdf_path: str) -> tuple[Shape, ...]:
    """One enclosing shape per link with collision geometry in the URDF."""
    root = etree.parse(urdf_path, etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    shapes = []
    for link in root.findall("link"):
        collisions = link.findall("collision")
        if not collisions:
            continue
        name = link.get("name")
        points = []
        for collision in collisions:
            T = _origin(collision)
            geometry = collision.find("geometry")
            mesh, box = geometry.find("mesh"), geometry.find("box")
            if box is not None and len(collisions) == 1:
                size = tuple(float(v) for v in box.get("size").split())
                shapes.append(Shape(name, "box", size, T))
                points = None
                break
            if mesh is None:
                raise ValueError(f"{urdf_path}: link {name}: only mesh and box collision shapes are supported")
            scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
            v = load_obj_vertices(mesh.get("filename")) * scale
            points.append(v @ T[:3, :3].T + T[:3, 3])
        if points:
            shapes.append(enclosing_shape(name, np.vstack(points)))
    return tuple(shapes)
