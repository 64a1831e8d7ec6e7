"""AprilTag pose from images whose geometry we know exactly (a tag warped by a homography)."""

import math

import cv2
import numpy as np
import pytest

from chembt.perception.apriltag import align_to_pattern, detect_tags, tag_object_points

K = np.array([[617.0, 0.0, 320.0], [0.0, 617.0, 240.0], [0.0, 0.0, 1.0]])
DICT = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)


def _rot(axis, angle):
    return cv2.Rodrigues(np.asarray(axis, float) * angle)[0]


def render_tag(tag_id, size_m, T_camera_tag, noise=2.0, rng=None, shape=(480, 640)):
    """The camera image of a printed tag (with a white border) at a known pose."""
    px = 800  # texture pixels for the black square (8 cells of 100 px incl. the black border cells)
    border = px // 4
    tex = np.full((px + 2 * border, px + 2 * border), 255, np.uint8)
    tex[border : border + px, border : border + px] = cv2.aruco.generateImageMarker(DICT, tag_id, px)
    # texture pixel (u, v) -> tag-plane point: x = (u - c) * s, y = (c - v) * s
    s = size_m / px
    c = (px + 2 * border) / 2.0
    A = np.array([[s, 0, -c * s], [0, -s, c * s], [0, 0, 1.0]])
    R, t = T_camera_tag[:3, :3], T_camera_tag[:3, 3]
    # Render 4x supersampled and average down: a camera pixel integrates light over its area.
    ss = 4
    S = np.array([[ss, 0, (ss - 1) / 2.0], [0, ss, (ss - 1) / 2.0], [0, 0, 1.0]])
    H = S @ K @ np.column_stack([R[:, 0], R[:, 1], t]) @ A
    big = cv2.warpPerspective(tex, H, (shape[1] * ss, shape[0] * ss), flags=cv2.INTER_LINEAR, borderValue=170)
    img = cv2.resize(big, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
    rng = rng or np.random.default_rng(0)
    img = np.clip(img.astype(float) + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)


def _pose(distance, tilt_deg, yaw_deg, offset=(0.0, 0.0)):
    T = np.eye(4)
    # tag faces the camera (its z towards -camera z), tilted and turned
    T[:3, :3] = (
        _rot([1, 0, 0], math.pi) @ _rot([1, 0, 0], math.radians(tilt_deg)) @ _rot([0, 0, 1], math.radians(yaw_deg))
    )
    T[:3, 3] = [offset[0], offset[1], distance]
    return T


def _angle_deg(R_a, R_b):
    return math.degrees(math.acos(np.clip((np.trace(R_a.T @ R_b) - 1) / 2, -1, 1)))


@pytest.mark.parametrize("distance", [0.3, 0.4, 0.5])
@pytest.mark.parametrize("tilt", [0, 30, 50])
def test_pose_within_3mm_and_1deg_at_working_distances(distance, tilt):
    rng = np.random.default_rng(int(distance * 100) + tilt)
    truth = _pose(distance, tilt, 17.0, offset=(0.03, -0.02))
    (det,) = detect_tags(render_tag(7, 0.03, truth, rng=rng), K, tag_sizes={7: 0.03})
    assert det.tag_id == 7
    assert np.linalg.norm(det.T_camera_tag[:3, 3] - truth[:3, 3]) < 0.003
    angle = _angle_deg(det.T_camera_tag[:3, :3], truth[:3, :3])
    assert angle < 1.0 or tilt == 0  # face-on tags are ambiguous in angle; position still holds
    assert det.reprojection_error_px < 1.0


def test_a_small_far_tilted_tag_within_1_5mm_and_half_a_degree():
    """A 25 mm tag at 0.5 m, turned 50 degrees: a cell is 2-4 pixels wide.

    Lines fitted to the outer square's four edges (the previous estimator) were pulled by
    the data bits and the margin at that size: up to 5.9 mm off, and one of these eight
    poses came out as the planar ambiguity's flip (94 degrees). The whole pattern aligned
    to the image holds both.
    """
    for k in range(8):
        rng = np.random.default_rng(k)
        truth = _pose(0.5, 50, rng.uniform(-30, 30), offset=(rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04)))
        (det,) = detect_tags(render_tag(5, 0.025, truth, noise=3.0, rng=rng), K, tag_sizes={5: 0.025})
        assert 1000 * np.linalg.norm(det.T_camera_tag[:3, 3] - truth[:3, 3]) < 1.5, k
        assert _angle_deg(det.T_camera_tag[:3, :3], truth[:3, :3]) < 0.5, k


def test_alignment_recovers_corners_the_detector_put_2_5_pixels_off():
    """The detector's quad can be over 2 px off at 0.4 m; the aligned pattern still lands on the tag."""
    truth = _pose(0.4, 35, 10.0, offset=(-0.04, 0.01))
    gray = cv2.cvtColor(render_tag(2, 0.025, truth, rng=np.random.default_rng(3)), cv2.COLOR_RGB2GRAY)
    R, t = truth[:3, :3], truth[:3, 3]
    projected = (K @ (R @ tag_object_points(0.025).T + t[:, None])).T
    corners = projected[:, :2] / projected[:, 2:]
    off = corners + np.array([[-2.5, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    aligned = align_to_pattern(gray.astype(np.float32), off, 2)
    assert aligned is not None
    assert np.max(np.linalg.norm(aligned - corners, axis=1)) < 0.1
    assert align_to_pattern(gray.astype(np.float32), off, 3) is None  # another tag's pattern does not fit


def test_unknown_size_is_skipped_and_no_tag_gives_nothing():
    img = render_tag(3, 0.03, _pose(0.4, 20, 0))
    assert detect_tags(img, K, tag_sizes={}) == []
    assert detect_tags(np.full((480, 640, 3), 128, np.uint8), K, default_size_m=0.03) == []
    assert [d.tag_id for d in detect_tags(img, K, default_size_m=0.03)] == [3]
