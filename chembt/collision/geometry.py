"""The robot's collision geometry: each link's collision mesh as a convex piece, with a bounding box.

For every link of the generated URDF (the same file pybullet loads), the vertices of its
collision mesh (pybullet_data's ``meshes/collision/*.obj``, placed by the collision origin)
become one convex polytope, their convex hull (qhull, through coal, which pinocchio loads anyway:
scipy.spatial would add half a second of imports to every ``chembt plan``). pybullet collides a link mesh as
its convex hull too, so both see the same solid; the Panda's collision meshes are convex
already (every vertex is a hull vertex), so nothing is lost either. fcl tests such a
polytope (100-150 vertices) against a primitive or another polytope by GJK in about
3 microseconds when they are apart.

Each piece also carries its tightest bounding box of two candidates (aligned with the link,
or with the principal axes of the vertices): the world-aligned box around it is the cheap
broad-phase test before fcl is asked. Links whose collision shape is a URDF box (panda8's
servo) keep that box.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import coal
import numpy as np
from lxml import etree

from chembt.geometry import rpy_matrix


@dataclass(frozen=True)
class Shape:
    """A link's collision piece: kind "convex" (vertices, faces) or a primitive "box" (x, y, z).

    ``T_link_shape`` is the frame of the piece's bounding box (its centre and axes);
    ``dims`` are that box's sizes; a convex piece's vertices are in that frame.
    """

    link: str
    kind: str
    dims: tuple
    T_link_shape: np.ndarray
    vertices: np.ndarray | None = field(default=None, repr=False)
    faces: np.ndarray | None = field(default=None, repr=False)  # (F, 3) vertex indices

    @property
    def half_extents(self) -> np.ndarray:
        return np.asarray(self.dims, dtype=float) / 2


def _origin(element) -> np.ndarray:
    T = np.eye(4)
    origin = element.find("origin") if element is not None else None
    if origin is not None:
        T[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
        T[:3, :3] = rpy_matrix([float(v) for v in origin.get("rpy", "0 0 0").split()])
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


def bounding_box(vertices: np.ndarray) -> tuple[tuple, np.ndarray]:
    """The smaller of the axis-aligned and the principal-axes box around the vertices: (sizes, T)."""
    centred = vertices - vertices.mean(0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    pca = axes.T
    if np.linalg.det(pca) < 0:
        pca[:, 2] *= -1
    best = None
    for R in (np.eye(3), pca):
        local = vertices @ R
        lo, hi = local.min(0), local.max(0)
        size = hi - lo
        if best is None or np.prod(size) < np.prod(best[0]):
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = R @ ((lo + hi) / 2)
            best = (tuple(float(v) for v in size), T)
    return best


def convex_hull(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hull's vertices (indices into ``vertices``, ascending) and its triangles (F, 3), in those indices.

    qhull's triangulated hull ("Qt"), as scipy.spatial.ConvexHull gives it (the same vertices and
    triangles); coal hands back copies of the input points, found again by their exact coordinates.
    """
    points = coal.StdVec_Vec3s()
    for v in np.asarray(vertices, dtype=float):
        points.append(v)
    hull = coal.Convex.convexHull(points, True, None)
    position = {tuple(v): i for i, v in enumerate(np.asarray(vertices, dtype=float).tolist())}
    index = np.array([position[tuple(hull.point(i).tolist())] for i in range(hull.num_points)])
    triangles = np.array([[index[t[j]] for j in range(3)] for t in map(hull.polygons, range(hull.num_polygons))])
    return np.sort(index), triangles


def convex_piece(link: str, vertices: np.ndarray) -> Shape:
    """The convex hull of the vertices, expressed in its bounding box's frame."""
    hull_vertices, triangles = convex_hull(vertices)
    points = vertices[hull_vertices]
    index = {int(v): i for i, v in enumerate(hull_vertices)}
    faces = np.array([[index[int(v)] for v in triangle] for triangle in triangles])
    size, T = bounding_box(points)
    local = (points - T[:3, 3]) @ T[:3, :3]
    return Shape(link, "convex", size, T, local, faces)


@lru_cache(maxsize=8)
def robot_shapes(urdf_path: str) -> tuple[Shape, ...]:
    """One collision piece per link with collision geometry in the URDF."""
    root = etree.parse(urdf_path, etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    shapes: list[Shape] = []
    for link in root.findall("link"):
        collisions = link.findall("collision")
        name = link.get("name")
        points = []
        for collision in collisions:
            T = _origin(collision)
            geometry = collision.find("geometry")
            mesh, box = geometry.find("mesh"), geometry.find("box")
            if box is not None:
                shapes.append(Shape(name, "box", tuple(float(v) for v in box.get("size").split()), T))
            elif mesh is not None:
                scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
                v = np.unique(load_obj_vertices(mesh.get("filename")) * scale, axis=0)
                points.append(v @ T[:3, :3].T + T[:3, 3])
            else:
                raise ValueError(f"{urdf_path}: link {name}: only mesh and box collision shapes are supported")
        if points:
            shapes.append(convex_piece(name, np.vstack(points)))
    return tuple(shapes)
