"""The simulated camera puts an edge where its own K says: the image a skill sees agrees with the intrinsics it is given."""

import cv2
import numpy as np
import pybullet as pb
import pytest

from chembt.sim import camera as cam

W, H, F = 160, 120, 150.0  # a small frame: the check is about where rows and columns fall, not the size


def edge_offsets(s: int, x0: int = 0, y0: int = 0) -> tuple[float, float]:
    """Mean offset (px) of a dark box's left and top edges from K's projection, over sub-pixel placements."""
    client = pb.connect(pb.DIRECT)
    try:
        shape = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=[0.5, 0.5, 0.01], rgbaColor=[0, 0, 0, 1], physicsClientId=client
        )
        body = pb.createMultiBody(0, -1, shape, basePosition=[0.5, 0.5, 1.0], physicsClientId=client)
        K = np.array([[F, 0.0, W / 2], [0.0, F, H / 2], [0.0, 0.0, 1.0]])
        view = cam.view_matrix(np.eye(4)).T.flatten().tolist()  # the camera at the origin looking along +z
        du, dv = [], []
        for k in range(8):
            left, top = 0.01 + k / 8 / F, 0.013 + k / 8 / F  # edges at u = F left + W/2, v = F top + H/2
            pb.resetBasePositionAndOrientation(body, [left + 0.5, top + 0.5, 1.0], [0, 0, 0, 1], physicsClientId=client)
            P = cam.region_projection(K, x0, y0, W - x0, H - y0, 0.03, 3.0, s)
            w, h = (W - x0) * s, (H - y0) * s
            _, _, rgba, _, _ = pb.getCameraImage(
                w,
                h,
                viewMatrix=view,
                projectionMatrix=P.T.flatten().tolist(),
                renderer=pb.ER_TINY_RENDERER,
                shadow=0,
                lightAmbientCoeff=1.0,
                lightDiffuseCoeff=0.0,
                lightSpecularCoeff=0.0,
                physicsClientId=client,
            )
            img = np.reshape(np.asarray(rgba, np.uint8), (h, w, 4))[:, :, :3].mean(axis=2).astype(np.float32)
            if s > 1:
                img = cv2.resize(img, (W - x0, H - y0), interpolation=cv2.INTER_AREA)
            lit = img.max()
            # the pixels left of (above) the dark box are lit: their count is the edge's place + 0.5 (centres at integers)
            u = img[-5, :].sum() / lit - 0.5 + x0
            v = img[:, -5].sum() / lit - 0.5 + y0
            du.append(u - (F * left + W / 2))
            dv.append(v - (F * top + H / 2))
        return float(np.mean(du)), float(np.mean(dv))
    finally:
        pb.disconnect(client)


@pytest.mark.parametrize("s", [1, 2])
def test_edges_land_where_the_intrinsics_project_them(s):
    du, dv = edge_offsets(s)
    assert abs(du) < 0.15 and abs(dv) < 0.15, (du, dv)  # rows were half an image pixel high at s = 2


def test_a_region_renders_its_pixels_where_the_full_frame_has_them():
    du, dv = edge_offsets(2, x0=8, y0=6)
    assert abs(du) < 0.15 and abs(dv) < 0.15, (du, dv)
