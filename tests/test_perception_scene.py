"""Fusing tag detections into vessel poses: views of a moved vessel, outliers, vessels not seen."""

import math

import numpy as np
from test_perception_apriltag import K, render_tag

from chembt.perception.scene import Observation, SceneEstimator
from chembt.perception.views import look_at, tag_views, tcp_for_camera
from chembt.resources import tree_file
from chembt.world.layout import load_lab, pose_matrix
from chembt.world.markers import tag_pose_in_vessel


def _moved(pose, dx, dy, dyaw):
    return pose @ pose_matrix((dx, dy, 0.0), dyaw)


def test_moved_beaker_is_found_within_3mm_from_views_of_its_nominal_pose():
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    beaker = lab.vessels["water_beaker"]
    truth = _moved(beaker.pose, 0.021, -0.017, math.radians(8))
    est = SceneEstimator(lab)
    rng = np.random.default_rng(3)
    for T_world_camera in tag_views(beaker)[:12:3]:
        T_camera_tag = np.linalg.inv(T_world_camera) @ truth @ tag_pose_in_vessel(beaker)
        est.add_image(render_tag(beaker.tag_id, beaker.tag_size_m, T_camera_tag, rng=rng), K, None, T_world_camera)
    found = est.estimate("water_beaker")
    assert found is not None and found.n_views >= 3
    assert np.linalg.norm(found.pose[:3, 3] - truth[:3, 3]) < 0.003
    yaw = math.atan2(found.pose[1, 0], found.pose[0, 0])
    assert abs(yaw - math.atan2(truth[1, 0], truth[0, 0])) < math.radians(1.5)
    np.testing.assert_allclose(found.pose[:3, 2], [0, 0, 1])  # fused upright
    assert est.missing(["water_beaker", "dish"]) == ["dish"]
    assert est.estimate("dish") is None


def test_an_outlier_view_is_rejected():
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    est = SceneEstimator(lab)
    good = lab.vessels["nacl_beaker"].pose
    for dx in (0.0, 0.001, -0.001, 0.0005):
        est.observations.setdefault("nacl_beaker", []).append(
            Observation("nacl_beaker", _moved(good, dx, 0, 0), 0.4, 0.3, 0.0)
        )
    est.observations["nacl_beaker"].append(Observation("nacl_beaker", _moved(good, 0.05, 0.02, 0), 0.4, 0.3, 0.0))
    found = est.estimate("nacl_beaker")
    assert found.n_rejected == 1 and found.n_views == 4
    assert np.linalg.norm(found.pose[:3, 3] - good[:3, 3]) < 0.001


def test_views_look_at_the_tag_and_map_to_the_camera_link():
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    for vessel in lab.vessels.values():
        tag = vessel.pose @ tag_pose_in_vessel(vessel)
        for T in tag_views(vessel)[:6]:
            to_tag = tag[:3, 3] - T[:3, 3]
            assert np.dot(T[:3, 2], to_tag / np.linalg.norm(to_tag)) > 0.9999  # optical axis on the tag
            assert np.dot(tag[:3, 2], -T[:3, 2]) > 0.3  # the tag faces the camera
            np.testing.assert_allclose(tcp_for_camera(T, lab.camera) @ lab.camera.T_link_camera, T, atol=1e-12)
    T = look_at(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 1.0]))
    np.testing.assert_allclose(T[:3, 0], [0, -1, 0], atol=1e-12)  # image x horizontal
