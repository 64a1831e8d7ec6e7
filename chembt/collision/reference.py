"""pybullet's collision queries on the same robot and scene, to check CollisionWorld against.

pybullet loads the same generated URDF and uses the convex hulls of the same collision
meshes; the scene objects are rebuilt from the CollisionWorld as pybullet primitives. Used by
tests and tools/bench_kinematics.py only (an evaluation aid, not a checker for planners).
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from chembt.geometry import quaternion_xyzw


class PybulletReference:
    """A DIRECT pybullet client holding the robot and the world's scene."""

    def __init__(self, world):
        self.p = p
        self.world = world
        self.robot = world.robot
        self.client = p.connect(p.DIRECT)
        self.body = p.loadURDF(str(self.robot.urdf_path), useFixedBase=True, physicsClientId=self.client)
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {p.getBodyInfo(self.body, physicsClientId=self.client)[0].decode(): -1}
        for j in range(p.getNumJoints(self.body, physicsClientId=self.client)):
            info = p.getJointInfo(self.body, j, physicsClientId=self.client)
            self.joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
        self.scene: dict[str, int] = {}
        for name, kind, dims, pose in world.scene_objects():
            if kind == "box":
                shape = p.createCollisionShape(
                    p.GEOM_BOX, halfExtents=[d / 2 for d in dims], physicsClientId=self.client
                )
            elif kind == "cylinder":
                shape = p.createCollisionShape(
                    p.GEOM_CYLINDER, radius=dims[0], height=dims[1], physicsClientId=self.client
                )
            else:
                raise ValueError(f"no pybullet counterpart for scene shape {kind!r}")
            self.scene[name] = p.createMultiBody(
                0, shape, -1, pose[:3, 3].tolist(), quaternion_xyzw(pose[:3, :3]), physicsClientId=self.client
            )

    def close(self) -> None:
        self.p.disconnect(self.client)

    def set_configuration(self, q) -> None:
        p = self.p
        for name, value in zip(self.robot.joint_names, q):
            p.resetJointState(self.body, self.joint_index[name], float(value), physicsClientId=self.client)
        for name in self.robot.finger_joint_names:
            p.resetJointState(
                self.body, self.joint_index[name], self.robot.finger_position, physicsClientId=self.client
            )

    def link_pose(self, link: str) -> np.ndarray:
        """World pose of a URDF link's frame as pybullet computes it."""
        p = self.p
        state = p.getLinkState(
            self.body, self.link_index[link], computeForwardKinematics=True, physicsClientId=self.client
        )
        T = np.eye(4)
        T[:3, :3] = np.reshape(p.getMatrixFromQuaternion(state[5]), (3, 3))
        T[:3, 3] = state[4]
        return T

    def scene_contacts(self, q, allowed=frozenset({("panda_link0", "table")})) -> set[tuple[str, str]]:
        """(link, scene object) pairs that pybullet finds touching (distance <= 0) at q."""
        p = self.p
        self.set_configuration(q)
        names = {index: name for name, index in self.link_index.items()}
        found = set()
        for scene_name, body in self.scene.items():
            for point in p.getClosestPoints(self.body, body, 0.0, physicsClientId=self.client):
                pair = (names[point[3]], scene_name)
                if point[8] <= 0.0 and pair not in allowed:
                    found.add(pair)
        return found

    def self_contacts(self, q, pairs) -> set[tuple[str, str]]:
        """The given link pairs that pybullet finds touching at q."""
        p = self.p
        self.set_configuration(q)
        found = set()
        for a, b in pairs:
            points = p.getClosestPoints(
                self.body, self.body, 0.0, self.link_index[a], self.link_index[b], physicsClientId=self.client
            )
            if any(point[8] <= 0.0 for point in points):
                found.add((a, b))
        return found
