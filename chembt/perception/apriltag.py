"""AprilTag 36h11 detection and pose from one camera image, with OpenCV.

Detection is ``cv2.aruco.ArucoDetector``. Its corners are then refined by aligning the
tag's whole known pattern (black frame, data bits and half the white border) to the
image (``align_to_pattern``: ECC image alignment under a homography), which averages
hundreds of edge pixels where fitting lines to the outer square's edges
(``refine_corners``, the fallback) sees four edges only and is pulled by the data bits
and the margin when a cell spans a few pixels. Pose is ``cv2.solvePnPGeneric`` with
``SOLVEPNP_IPPE_SQUARE``, which returns both solutions of the planar ambiguity: we keep
the one with the smaller reprojection error among those facing the camera.

Tag frame (facts.md): x right, y up in the printed tag, z out of the tag towards the
viewer; corners ordered (-L/2, L/2), (L/2, L/2), (L/2, -L/2), (-L/2, -L/2).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

_DICTIONARY = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)


def _detector() -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 4
    params.cornerRefinementMaxIterations = 50
    params.cornerRefinementMinAccuracy = 0.01
    return cv2.aruco.ArucoDetector(_DICTIONARY, params)


_DETECTOR = _detector()


@dataclass(frozen=True)
class TagDetection:
    tag_id: int
    corners: np.ndarray  # (4, 2) pixels, in the order of the tag's object points
    T_camera_tag: np.ndarray  # 4x4
    reprojection_error_px: float
    ambiguity: float  # error of the rejected solution / error of the kept one (>1; large is unambiguous)
    candidates: tuple = ()  # every (T_camera_tag, reprojection error) IPPE found, best first

    def alternatives(self) -> list:
        """The other candidates than the kept pose: the planar ambiguity's flip, if any."""
        return [T for T, _ in self.candidates[1:]]

    @property
    def distance_m(self) -> float:
        return float(np.linalg.norm(self.T_camera_tag[:3, 3]))


def _sample(gray: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinear intensities at sub-pixel points (N, 2) as x, y."""
    maps = points.astype(np.float32).reshape(-1, 1, 2)
    return cv2.remap(gray, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel().astype(float)


def refine_corners(gray: np.ndarray, corners: np.ndarray, samples: int = 24, reach: float = 3.0) -> np.ndarray:
    """Corners from lines fitted to sub-pixel edge points of the tag's outer black square.

    The detector's corners come from a polygon fit and are off by up to a pixel. As the
    AprilTag library does, we find the black-to-white transition along each edge's normal
    (where the intensity crosses halfway between the dark inside and the bright margin),
    fit a line to each edge, and intersect neighbouring lines. Falls back to the input
    when an edge has too few clean transitions (a tag at the image border, a shadow).
    """
    gray = gray.astype(np.float32)
    center = corners.mean(axis=0)
    lines = []
    steps = np.linspace(-reach, reach, int(reach * 8) + 1)
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        direction = (b - a) / max(np.linalg.norm(b - a), 1e-9)
        normal = np.array([-direction[1], direction[0]])
        if normal @ ((a + b) / 2 - center) < 0:
            normal = -normal  # pointing out of the tag
        edge_points = []
        for f in np.linspace(0.15, 0.85, samples):
            base = a + f * (b - a)
            profile = _sample(gray, base + steps[:, None] * normal)
            dark, bright = profile[: len(steps) // 4].mean(), profile[-len(steps) // 4 :].mean()
            if bright - dark < 20:
                continue
            level = (dark + bright) / 2
            above = np.nonzero(profile >= level)[0]
            if len(above) == 0 or above[0] == 0:
                continue
            k = above[0]
            frac = (level - profile[k - 1]) / max(profile[k] - profile[k - 1], 1e-9)
            edge_points.append(base + (steps[k - 1] + frac * (steps[k] - steps[k - 1])) * normal)
        if len(edge_points) < samples // 3:
            return corners
        vx, vy, x0, y0 = cv2.fitLine(np.asarray(edge_points, np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        lines.append((np.array([x0, y0]), np.array([vx, vy])))
    refined = np.empty_like(corners)
    for i in range(4):
        (p1, d1), (p2, d2) = lines[i - 1], lines[i]  # edges meeting at corner i
        A = np.column_stack([d1, -d2])
        if abs(np.linalg.det(A)) < 1e-6:
            return corners
        t = np.linalg.solve(A, p2 - p1)
        refined[i] = p1 + t[0] * d1
    if np.max(np.linalg.norm(refined - corners, axis=1)) > 2.0:
        return corners  # the lines disagree with the detection: trust the detector
    return refined


MARKER_CELLS = 8  # the 36h11 marker's side in cells, its black frame included (the tag size measures this)
_MARGIN_CELLS = 0.5  # of the one-cell white border every 36h11 tag has: what lies beyond it is unknown
_ECC_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)


@lru_cache(maxsize=64)
def _pattern(tag_id: int, cell_px: int) -> np.ndarray:
    """The tag as a camera would see it face-on, ``cell_px`` pixels a cell: marker and half its white border.

    Drawn 16 times finer and area-averaged down, so an edge falls between pixels as it
    does on a sensor. Float32, 0 black to 255 white.
    """
    fine = 16
    marker = cv2.aruco.generateImageMarker(_DICTIONARY, tag_id, MARKER_CELLS * cell_px * fine)
    pad = _pattern_pad(cell_px) * fine
    padded = cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    side = padded.shape[0] // fine
    return cv2.resize(padded, (side, side), interpolation=cv2.INTER_AREA).astype(np.float32)


def _pattern_pad(cell_px: int) -> int:
    return max(int(round(_MARGIN_CELLS * cell_px)), 1)


def align_to_pattern(
    gray: np.ndarray, corners: np.ndarray, tag_id: int, min_correlation: float = 0.8
) -> np.ndarray | None:
    """The outer corners (4, 2) of the tag's black square, from its whole pattern aligned to the (float32) image.

    ``cv2.findTransformECC`` finds the homography that maps the known pattern onto the
    image, starting from ``corners``; its correlation ignores the lighting's gain and
    offset. The pattern is drawn at least as finely as the tag appears (8 pixels a cell at
    the least) and blurred by a camera pixel's footprint (0.4 px, as the image is), so that
    neither image is sharper than the other. None when ECC does not converge, or the
    aligned pattern correlates less than ``min_correlation`` with the image, or a corner
    moved by more than a cell (it locked onto something else). The detector's corners can
    be 2 pixels off: so far is not a failure.
    """
    side_px = float(np.mean(np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)))
    cell_px = int(np.clip(np.ceil(side_px / MARKER_CELLS), 8, 24))
    pattern = cv2.GaussianBlur(_pattern(tag_id, cell_px), (0, 0), 0.4 * cell_px * MARKER_CELLS / max(side_px, 1.0))
    o = _pattern_pad(cell_px) - 0.5  # the black square's corner: pixel centres are at integers
    far = o + MARKER_CELLS * cell_px
    square = np.array([[o, o], [far, o], [far, far], [o, far]], np.float32)
    # ECC takes the image's gradients everywhere: give it the tag's surroundings only
    reach = side_px / 4.0 + 4.0
    x0, y0 = np.maximum(np.floor(corners.min(axis=0) - reach), 0).astype(int)
    x1, y1 = np.ceil(corners.max(axis=0) + reach).astype(int) + 1
    window = gray[y0:y1, x0:x1]
    H = cv2.getPerspectiveTransform(square, (corners - [x0, y0]).astype(np.float32))
    try:
        correlation, H = cv2.findTransformECC(
            pattern, window, H.astype(np.float32), cv2.MOTION_HOMOGRAPHY, _ECC_CRITERIA, None, 1
        )
    except cv2.error:  # not converged: a tag too blurred, dark or cut by the image border
        return None
    aligned = cv2.perspectiveTransform(square.reshape(-1, 1, 2), H).reshape(4, 2).astype(np.float64) + [x0, y0]
    moved = np.max(np.linalg.norm(aligned - corners, axis=1))
    if correlation < min_correlation or moved > max(2.0, side_px / MARKER_CELLS):
        return None
    return aligned


def tag_object_points(size_m: float) -> np.ndarray:
    h = size_m / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def _to_matrix(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T


def detect_tags(
    rgb: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray | None = None,
    tag_sizes: dict[int, float] | None = None,
    default_size_m: float | None = None,
    min_perimeter_px: float = 40.0,
) -> list[TagDetection]:
    """Every AprilTag 36h11 in an RGB image whose size is known, with its pose in the camera frame.

    ``tag_sizes`` maps tag ids to their printed edge length in metres; tags not in it use
    ``default_size_m`` or are skipped (a pose needs the size). Tags whose image is smaller
    than ``min_perimeter_px`` are skipped: their corners are too coarse for a pose.
    """
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if rgb.ndim == 3 else rgb
    corners, ids, _ = _DETECTOR.detectMarkers(gray)
    if ids is None:
        return []
    dist = np.zeros(5) if dist is None else np.asarray(dist, dtype=float)
    gray_f = gray.astype(np.float32)
    out: list[TagDetection] = []
    for quad, raw_id in zip(corners, ids.ravel()):
        tag_id = int(raw_id)
        size = (tag_sizes or {}).get(tag_id, default_size_m)
        if size is None:
            continue
        detected = quad.reshape(4, 2).astype(np.float64)
        image_points = align_to_pattern(gray_f, detected, tag_id)
        if image_points is None:
            image_points = refine_corners(gray, detected)
        perimeter = float(np.sum(np.linalg.norm(np.roll(image_points, -1, axis=0) - image_points, axis=1)))
        if perimeter < min_perimeter_px:
            continue
        n, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            tag_object_points(size), image_points, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        if n == 0:
            continue
        errors = np.asarray(errors, dtype=float).ravel()
        candidates = [(_to_matrix(r, t), float(e)) for r, t, e in zip(rvecs, tvecs, errors)]
        # The tag's z axis must point towards the camera (its face is what we see).
        facing = [(T, e) for T, e in candidates if T[:3, 2] @ -T[:3, 3] > 0]
        candidates = sorted(facing or candidates, key=lambda c: c[1])
        best, best_err = candidates[0]
        other_err = candidates[1][1] if len(candidates) > 1 else np.inf
        ambiguity = other_err / max(best_err, 1e-9)
        out.append(TagDetection(tag_id, image_points, best, best_err, float(ambiguity), tuple(candidates)))
    return out
