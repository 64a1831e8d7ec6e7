"""Mesh and texture files the pybullet world needs, written once into a cache folder.

pybullet's primitive cylinder is closed at the top, so a camera looking into a dish would
see a lid: vessels are open-topped meshes (outer and inner walls, rim, bottom). AprilTags
are textured quads whose texture coordinates put the printed tag the right way up, so the
tag frame of :mod:`chembt.world.markers` is exactly what a detector recovers.
Files are keyed by their parameters and by the code that draws them (:func:`source_key`:
an edit of this module or of the tag drawing makes new files), and written atomically
(parallel runs share them). They hold no paths, so any environment may share them.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import tempfile
from pathlib import Path

import cv2

from chembt.world import markers


@functools.cache
def source_key() -> str:
    """A short hash of the code the files are generated from (this module and the tag drawing)."""
    digest = hashlib.sha256()
    for module in (__file__, markers.__file__):
        digest.update(hashlib.sha256(Path(module).read_bytes()).digest())
    return digest.hexdigest()[:10]


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = Path(base) / "chembt" / "sim"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        path = Path(tempfile.gettempdir()) / f"chembt-sim-{os.getuid()}"
        path.mkdir(parents=True, exist_ok=True)
    return path


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def open_vessel_obj(radius: float, height: float, wall: float, segments: int = 40) -> Path:
    """An open cylinder: outer wall, inner wall, rim ring, outer and inner bottom (vessel frame, z up)."""
    path = cache_dir() / f"vessel_r{radius:.5f}_h{height:.5f}_w{wall:.5f}_n{segments}_{source_key()}.obj"
    if path.exists():
        return path
    ri = max(radius - wall, 0.2 * radius)
    zb = min(wall, 0.3 * height)
    v: list[tuple[float, float, float]] = []
    vn: list[tuple[float, float, float]] = []
    faces: list[str] = []
    ring = []
    for i in range(segments):
        a = 2 * math.pi * i / segments
        ring.append((math.cos(a), math.sin(a)))

    def vid(p):
        v.append(p)
        return len(v)

    def nid(n):
        vn.append(n)
        return len(vn)

    n_up, n_down = nid((0, 0, 1)), nid((0, 0, -1))
    c_bot, c_in = vid((0, 0, 0)), vid((0, 0, zb))
    for i in range(segments):
        (c0, s0), (c1, s1) = ring[i], ring[(i + 1) % segments]
        o0b, o1b = vid((radius * c0, radius * s0, 0)), vid((radius * c1, radius * s1, 0))
        o0t, o1t = vid((radius * c0, radius * s0, height)), vid((radius * c1, radius * s1, height))
        i0b, i1b = vid((ri * c0, ri * s0, zb)), vid((ri * c1, ri * s1, zb))
        i0t, i1t = vid((ri * c0, ri * s0, height)), vid((ri * c1, ri * s1, height))
        cm, sm = math.cos(2 * math.pi * (i + 0.5) / segments), math.sin(2 * math.pi * (i + 0.5) / segments)
        n_out, n_in = nid((cm, sm, 0)), nid((-cm, -sm, 0))
        faces += [f"f {o0b}//{n_out} {o1b}//{n_out} {o1t}//{n_out}", f"f {o0b}//{n_out} {o1t}//{n_out} {o0t}//{n_out}"]
        faces += [f"f {i0b}//{n_in} {i1t}//{n_in} {i1b}//{n_in}", f"f {i0b}//{n_in} {i0t}//{n_in} {i1t}//{n_in}"]
        faces += [f"f {o0t}//{n_up} {o1t}//{n_up} {i1t}//{n_up}", f"f {o0t}//{n_up} {i1t}//{n_up} {i0t}//{n_up}"]
        faces += [f"f {c_bot}//{n_down} {o1b}//{n_down} {o0b}//{n_down}"]
        faces += [f"f {c_in}//{n_up} {i0b}//{n_up} {i1b}//{n_up}"]
    text = "# open vessel\n" + "".join(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in v)
    text += "".join(f"vn {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in vn) + "\n".join(faces) + "\n"
    _write_atomic(path, text.encode())
    return path


def tag_quad_obj(side: float) -> Path:
    """A square of ``side`` in the xy plane, normal +z, texture upright (image top towards +y)."""
    path = cache_dir() / f"tag_quad_{side:.5f}_{source_key()}.obj"
    if path.exists():
        return path
    h = 0.5 * side
    text = (
        "# textured tag quad\n"
        f"v {-h:.6f} {-h:.6f} 0\nv {h:.6f} {-h:.6f} 0\nv {h:.6f} {h:.6f} 0\nv {-h:.6f} {h:.6f} 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n"
    )
    _write_atomic(path, text.encode())
    return path


def tag_texture_png(tag_id: int, pixels: int = 240) -> Path:
    """The printed tag (with its white border) as an RGB PNG for pybullet's loadTexture."""
    path = cache_dir() / f"tag36h11_{tag_id}_{pixels}_{source_key()}.png"
    if path.exists():
        return path
    image = cv2.cvtColor(markers.tag_image(tag_id, pixels), cv2.COLOR_GRAY2BGR)
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("could not encode the tag texture")
    _write_atomic(path, data.tobytes())
    return path
