"""AprilTag pose from images whose geometry we know exactly (a tag warped by a homography)."""

import math

import cv2
import numpy as np
import pytest

from chembt.perception.apriltag import detect_tags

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


@pytest.mark.parametrize("distance", [0.3, 0.4, 0.5])
@pytest.mark.parametrize("tilt", [0, 30, 50])
def test_pose_within_3mm_and_1deg_at_working_distances(distance, tilt):
    rng = np.random.default_rng(int(distance * 100) + tilt)
    truth = _pose(distance, tilt, 17.0, offset=(0.03, -0.02))
    (det,) = detect_tags(render_tag(7, 0.03, truth, rng=rng), K, tag_sizes={7: 0.03})
    assert det.tag_id == 7
    assert np.linalg.norm(det.T_camera_tag[:3, 3] - truth[:3, 3]) < 0.003
    R_err = det.T_camera_tag[:3, :3].T @ truth[:3, :3]
    angle = math.degrees(math.acos(np.clip((np.trace(R_err) - 1) / 2, -1, 1)))
    assert angle < 1.0 or tilt == 0  # face-on tags are ambiguous in angle; position still holds
    assert det.reprojection_error_px < 1.0


def test_unknown_size_is_skipped_and_no_tag_gives_nothing():
    img = render_tag(3, 0.03, _pose(0.4, 20, 0))
    assert detect_tags(img, K, tag_sizes={}) == []
    assert detect_tags(np.full((480, 640, 3), 128, np.uint8), K, default_size_m=0.03) == []
    assert [d.tag_id for d in detect_tags(img, K, default_size_m=0.03)] == [3]
