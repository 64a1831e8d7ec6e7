"""Perception against the simulator's renders: tags found, poses within 3 mm of the truth."""

import numpy as np
import pytest

from chembt.motion.timing import time_path
from chembt.perception.scene import SceneEstimator
from chembt.perception.views import tag_views, tcp_for_camera
from chembt.resources import tree_file
from chembt.world.layout import load_lab


@pytest.fixture(scope="module")
def sim():
    from chembt.sim import SimBackend

    backend = SimBackend(load_lab(tree_file("labs/paper_lab.yaml")), seed=4)
    yield backend
    backend.close()


def _move_camera(backend, T_world_camera):
    lab, robot = backend.lab, backend.robot
    q0 = backend.arm.joint_state().positions
    goals = robot.ik(tcp_for_camera(T_world_camera, lab.camera), lab.camera.link, q_seed=q0, n_solutions=1, timeout=0.1)
    if not goals:
        return False
    backend.arm.follow(time_path(robot, np.vstack([q0, goals[0]])))
    while backend.arm.is_following():
        backend.step(0.05)
    return True


@pytest.mark.parametrize("vessel_id", ["water_beaker", "dish"])
def test_rendered_tags_give_vessel_poses_within_3mm(sim, vessel_id):
    lab = sim.lab
    estimator = SceneEstimator(lab)
    seen = 0
    for T in tag_views(lab.vessels[vessel_id])[:24:3]:
        if not _move_camera(sim, T):
            continue
        image = sim.camera.capture()
        intr = sim.camera.intrinsics()
        if estimator.add_image(image.rgb, intr.K, intr.dist, sim.camera.pose(), image.stamp):
            seen += 1
        if seen == 2:
            break
    assert seen == 2
    truth = sim.truth.vessel_pose(vessel_id)
    nominal_offset = np.linalg.norm(lab.vessels[vessel_id].pose[:3, 3] - truth[:3, 3])
    found = estimator.estimate(vessel_id)
    error = np.linalg.norm(found.pose[:3, 3] - truth[:3, 3])
    assert error < 0.003, (error, nominal_offset)
