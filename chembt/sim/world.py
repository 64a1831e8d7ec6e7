"""The pybullet scene built from a lab layout: table, devices, robot, vessels with their tags.

pybullet supplies the geometry: link poses of the robot at its joint states, the vessels'
poses, collision queries between the robot and the bench, and the rendered camera images.
The arm is kinematic (joint states are set each control step from what was commanded), so
nothing is integrated here: the simulator's own models (chembt.sim.flow, contents,
thermal, scales) run on top, driven by the poses this scene reports.

Every body is created in a private physics client, so several simulators can live in one
process (tests do).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
from collections.abc import Set

import numpy as np

from chembt.errors import InputError
from chembt.geometry import quaternion_xyzw
from chembt.sim import meshes
from chembt.world.markers import printed_size_m, tag_pose_in_vessel


@contextlib.contextmanager
def _quiet_stdout():
    """pybullet's C code prints banners ("pybullet build time", "argv[0]=") on stdout: keep them off the CLI's output."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


with _quiet_stdout():
    import pybullet
    from pybullet_utils import bullet_client

GLASS_RGBA = [0.80, 0.86, 0.92, 1.0]
TABLE_RGBA = [0.62, 0.52, 0.40, 1.0]
HOTPLATE_RGBA = [0.93, 0.93, 0.92, 1.0]
PLATE_TOP_RGBA = [0.20, 0.20, 0.22, 1.0]  # the hotplate's dark ceramic top: contrast for turbidity
BALANCE_RGBA = [0.55, 0.57, 0.60, 1.0]
PAN_RGBA = [0.78, 0.78, 0.80, 1.0]
BUBBLES = 14
# render's cache: contents that changed less than this since the kept image look the same
LOOK_COLOUR_TOLERANCE = 1.0 / 255.0  # one step of the 8-bit image, below the sensor noise
LOOK_HEIGHT_TOLERANCE_M = 5e-5  # a tenth of a pixel at the working distances
HIDDEN = [0.0, 0.0, -5.0]


def pose_from(position, quaternion) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.reshape(pybullet.getMatrixFromQuaternion(quaternion), (3, 3))
    T[:3, 3] = position
    return T


class SimWorld:
    """The bodies of one simulated lab in their own pybullet client."""

    def __init__(self, lab, robot, vessel_poses: dict[str, np.ndarray], gui: bool = False):
        self.lab = lab
        self.robot = robot
        self.gui = gui
        if (
            gui
            and sys.platform.startswith("linux")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        ):
            raise InputError(
                "simulator: the pybullet GUI (--gui) needs a display and DISPLAY is not set; run without --gui"
            )
        try:
            with _quiet_stdout():
                self.p = bullet_client.BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        except pybullet.error as exc:
            where = "the pybullet GUI (--gui) needs a display" if gui else "pybullet could not start"
            raise InputError(f"simulator: {where}: {exc}") from None
        self.cid = self.p._client
        self.p.setGravity(0, 0, -9.81)
        if gui:
            self.p.configureDebugVisualizer(pybullet.COV_ENABLE_GUI, 0)
        self.bodies: dict[str, int] = {}
        self._build_table()
        for device in lab.devices.values():
            self._build_device(device)
        self.robot_id = self.p.loadURDF(
            str(robot.urdf_path),
            basePosition=list(lab.robot.base[:3, 3]),
            baseOrientation=quaternion_xyzw(lab.robot.base[:3, :3]),
            useFixedBase=True,
        )
        self.base_link = self.p.getBodyInfo(self.robot_id)[0].decode()
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        for i in range(self.p.getNumJoints(self.robot_id)):
            info = self.p.getJointInfo(self.robot_id, i)
            self.joint_index[info[1].decode()] = i
            self.link_index[info[12].decode()] = i
        missing = [j for j in (*robot.joint_names, *robot.finger_joint_names) if j not in self.joint_index]
        if missing:
            raise RuntimeError(f"{robot.name}: the URDF lacks joints {missing}")
        self.arm_joints = [self.joint_index[j] for j in robot.joint_names]
        self.finger_joints = [self.joint_index[j] for j in robot.finger_joint_names]
        self._all_joints = self.arm_joints + self.finger_joints
        self.vessel_ids: dict[str, int] = {}
        self.content_ids: dict[str, int] = {}
        self.tag_ids: dict[str, int] = {}
        self.tag_offsets: dict[str, np.ndarray] = {}
        self.vessel_poses: dict[str, np.ndarray] = {}
        self.surface_heights: dict[str, float] = {}
        self._hidden: dict[str, bool] = {}
        for vid, vessel in lab.vessels.items():
            self._build_vessel(vessel, vessel_poses[vid])
        bubble_shape = self.p.createVisualShape(pybullet.GEOM_SPHERE, radius=0.0016, rgbaColor=[0.97, 0.97, 0.97, 1.0])
        self.bubble_ids = [self.p.createMultiBody(0, -1, bubble_shape, basePosition=HIDDEN) for _ in range(BUBBLES)]
        # what the visible scene depends on, by value (see render's cache)
        self._arm_look: bytes = b""
        self._contents_looks: dict[str, np.ndarray] = {}  # vid -> (surface height, r, g, b, a)
        self._bubbles_look: bytes = b""
        self._render_cache: tuple[bytes, dict[str, np.ndarray], np.ndarray] | None = None

    # -- construction ----------------------------------------------------------------
    def _box(self, name: str, half, position, quaternion, rgba, collide: bool = True) -> int:
        visual = self.p.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        collision = self.p.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half) if collide else -1
        body = self.p.createMultiBody(0, collision, visual, basePosition=position, baseOrientation=quaternion)
        self.bodies[name] = body
        return body

    def _build_table(self) -> None:
        t = self.lab.table
        half = [t.size_m[0] / 2, t.size_m[1] / 2, t.thickness_m / 2]
        self._box("table", half, [t.center_xy[0], t.center_xy[1], -t.thickness_m / 2], [0, 0, 0, 1], TABLE_RGBA)

    def _build_device(self, device) -> None:
        w, d, h = device.size_m
        q = quaternion_xyzw(device.pose[:3, :3])
        centre = device.pose[:3, 3] + device.pose[:3, :3] @ np.array([0, 0, h / 2])
        is_hotplate = device.model == "ika_ret_control_visc"
        self._box(device.id, [w / 2, d / 2, h / 2], list(centre), q, HOTPLATE_RGBA if is_hotplate else BALANCE_RGBA)
        top = device.top_center()
        radius = min(w, d) * (0.45 if is_hotplate else 0.35)
        disk = self.p.createVisualShape(
            pybullet.GEOM_CYLINDER, radius=radius, length=0.002, rgbaColor=PLATE_TOP_RGBA if is_hotplate else PAN_RGBA
        )
        self.bodies[f"{device.id}/top"] = self.p.createMultiBody(
            0, -1, disk, basePosition=list(top - [0, 0, 0.0009]), baseOrientation=q
        )

    def _build_vessel(self, vessel, pose: np.ndarray) -> None:
        visual = self.p.createVisualShape(
            pybullet.GEOM_MESH,
            fileName=str(meshes.open_vessel_obj(vessel.radius_m, vessel.height_m, vessel.wall_m)),
            rgbaColor=GLASS_RGBA,
        )
        collision = self.p.createCollisionShape(
            pybullet.GEOM_CYLINDER,
            radius=vessel.radius_m,
            height=vessel.height_m,
            collisionFramePosition=[0, 0, vessel.height_m / 2],
        )
        self.vessel_ids[vessel.id] = self.p.createMultiBody(
            0, collision, visual, basePosition=list(pose[:3, 3]), baseOrientation=quaternion_xyzw(pose[:3, :3])
        )
        inner = max(vessel.radius_m - vessel.wall_m, 0.5 * vessel.radius_m) * 0.985
        disk = self.p.createVisualShape(
            pybullet.GEOM_CYLINDER, radius=inner, length=0.0015, rgbaColor=[0.3, 0.35, 0.4, 1]
        )
        self.content_ids[vessel.id] = self.p.createMultiBody(0, -1, disk, basePosition=HIDDEN)
        if vessel.tag_id is not None:
            side = printed_size_m(vessel.tag_size_m)
            quad = self.p.createVisualShape(
                pybullet.GEOM_MESH, fileName=str(meshes.tag_quad_obj(side)), rgbaColor=[1, 1, 1, 1]
            )
            tag_body = self.p.createMultiBody(0, -1, quad, basePosition=HIDDEN)
            texture = self.p.loadTexture(str(meshes.tag_texture_png(vessel.tag_id)))
            self.p.changeVisualShape(tag_body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1])
            self.tag_ids[vessel.id] = tag_body
            self.tag_offsets[vessel.id] = tag_pose_in_vessel(vessel)
        self.surface_heights[vessel.id] = -1.0
        self.set_vessel_pose(vessel.id, pose)

    # -- state -------------------------------------------------------------------------
    def set_arm(self, q: np.ndarray, finger_width: float) -> None:
        half = 0.5 * float(finger_width)
        values = [[float(x)] for x in q] + [[half]] * len(self.finger_joints)
        self._arm_look = np.asarray(q, dtype=float).tobytes() + np.float64(half).tobytes()
        pybullet.resetJointStatesMultiDof(self.robot_id, self._all_joints, values, physicsClientId=self.cid)

    def link_pose(self, link: str) -> np.ndarray:
        index = self.link_index.get(link)
        if index is None:
            raise ValueError(f"{self.robot.name} has no link {link!r}")
        state = self.p.getLinkState(self.robot_id, index, computeForwardKinematics=True)
        return pose_from(state[4], state[5])

    def set_vessel_pose(self, vid: str, T: np.ndarray) -> None:
        self.vessel_poses[vid] = T.copy()
        pybullet.resetBasePositionAndOrientation(
            self.vessel_ids[vid], T[:3, 3].tolist(), quaternion_xyzw(T[:3, :3]), physicsClientId=self.cid
        )
        if vid in self.tag_ids:
            Tt = T @ self.tag_offsets[vid]
            pybullet.resetBasePositionAndOrientation(
                self.tag_ids[vid], Tt[:3, 3].tolist(), quaternion_xyzw(Tt[:3, :3]), physicsClientId=self.cid
            )
        self._place_contents(vid)

    def set_contents_look(self, vid: str, surface_height: float, rgba) -> None:
        """Show the contents' top surface ``surface_height`` above the bottom (negative: empty)."""
        self.surface_heights[vid] = surface_height
        self._contents_looks[vid] = np.array([surface_height, *rgba], dtype=float)
        self.p.changeVisualShape(self.content_ids[vid], -1, rgbaColor=list(rgba))
        self._place_contents(vid)

    def _place_contents(self, vid: str) -> None:
        z = self.surface_heights.get(vid, -1.0)
        if z <= 0:
            if self._hidden.get(vid) is not True:
                self.p.resetBasePositionAndOrientation(self.content_ids[vid], HIDDEN, [0, 0, 0, 1])
                self._hidden[vid] = True
            return
        self._hidden[vid] = False
        T = self.vessel_poses[vid].copy()
        T[:3, 3] = T[:3, 3] + T[:3, 2] * (z - 0.00075)
        self.p.resetBasePositionAndOrientation(self.content_ids[vid], list(T[:3, 3]), quaternion_xyzw(T[:3, :3]))

    def show_bubbles(self, points: np.ndarray | None) -> None:
        self._bubbles_look = b"" if points is None else np.asarray(points, dtype=float).tobytes()
        for k, body in enumerate(self.bubble_ids):
            where = HIDDEN if points is None or k >= len(points) else list(points[k])
            self.p.resetBasePositionAndOrientation(body, where, [0, 0, 0, 1])

    # -- queries ----------------------------------------------------------------------
    def robot_contacts(self, ignore: Set[str] = frozenset(), margin: float = 0.0) -> list[dict]:
        """Robot links touching (or within ``margin`` of) the table, devices or vessels."""
        hits = []
        named = {**{k: v for k, v in self.bodies.items() if "/" not in k}, **self.vessel_ids}
        for name, body in named.items():
            if name in ignore:
                continue
            for point in self.p.getClosestPoints(self.robot_id, body, distance=margin):
                link = point[3]
                link_name = self.p.getJointInfo(self.robot_id, link)[12].decode() if link >= 0 else self.base_link
                if name == "table" and link_name == "panda_link0":
                    continue  # the robot is bolted to the table
                hits.append({"link": link_name, "object": name, "distance_m": float(point[8])})
        return hits

    def vessel_contacts(self, vid: str, margin: float = 0.0) -> list[dict]:
        """A (carried) vessel touching the table, a device or another vessel."""
        hits = []
        named = {**{k: v for k, v in self.bodies.items() if "/" not in k}, **self.vessel_ids}
        for name, body in named.items():
            if name == vid:
                continue
            for point in self.p.getClosestPoints(self.vessel_ids[vid], body, distance=margin):
                if point[8] < margin:
                    hits.append({"link": vid, "object": name, "distance_m": float(point[8])})
                    break
        return hits

    def _scene_key(self, width: int, height: int, view: np.ndarray, projection: np.ndarray, light: dict) -> bytes:
        """What a rendered image depends on exactly: camera, light, arm, vessel poses, bubbles (contents: _looks_alike)."""
        parts = [
            np.array([width, height], dtype=np.int64).tobytes(),
            np.asarray(view, dtype=float).tobytes(),
            np.asarray(projection, dtype=float).tobytes(),
            repr(sorted(light.items())).encode(),
            self._arm_look,
            self._bubbles_look,
        ]
        parts += [vid.encode() + T.tobytes() for vid, T in sorted(self.vessel_poses.items())]
        return hashlib.blake2b(b"|".join(parts), digest_size=16).digest()

    def _looks_alike(self, kept: dict[str, np.ndarray]) -> bool:
        """The contents look as they did when the kept image was rendered (within the tolerances)."""
        if kept.keys() != self._contents_looks.keys():
            return False
        for vid, now in self._contents_looks.items():
            then = kept[vid]
            if (
                abs(now[0] - then[0]) > LOOK_HEIGHT_TOLERANCE_M
                or np.max(np.abs(now[1:] - then[1:])) > LOOK_COLOUR_TOLERANCE
            ):
                return False
        return True

    def render(self, width: int, height: int, view: np.ndarray, projection: np.ndarray, light: dict) -> np.ndarray:
        """An RGB uint8 image from the TinyRenderer (view and projection as 4x4 OpenGL matrices).

        The clean image of an unchanged scene is the same every time, and the TinyRenderer
        takes up to half a second for a close view: the last image is kept and given again
        while nothing visible has changed (the camera's noise is added afterwards, per frame).
        Contents that change while the camera looks (a solution clearing as it dissolves)
        count as changed once their colour has moved a step of the 8-bit image (the sensor's
        noise is several) or their surface a tenth of a pixel from the kept image's.
        """
        key = self._scene_key(width, height, view, projection, light)
        cache = self._render_cache
        if cache is not None and cache[0] == key and self._looks_alike(cache[1]):
            return cache[2].copy()
        rgb = self._render_uncached(width, height, view, projection, light)
        self._render_cache = (key, {vid: look.copy() for vid, look in self._contents_looks.items()}, rgb)
        return rgb.copy()

    def _render_uncached(
        self, width: int, height: int, view: np.ndarray, projection: np.ndarray, light: dict
    ) -> np.ndarray:
        _, _, rgba, _, _ = self.p.getCameraImage(
            width,
            height,
            viewMatrix=view.T.flatten().tolist(),
            projectionMatrix=projection.T.flatten().tolist(),
            renderer=pybullet.ER_TINY_RENDERER,
            shadow=0,
            lightDirection=list(light["direction"]),
            lightAmbientCoeff=light["ambient"],
            lightDiffuseCoeff=light["diffuse"],
            lightSpecularCoeff=light["specular"],
        )
        return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3]

    def close(self) -> None:
        try:
            self.p.disconnect()
        except pybullet.error:  # already gone
            pass
