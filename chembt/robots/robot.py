"""One robot object: its URDF (shared with pybullet), limits, FK, Jacobians and IK (pinocchio).

The finger joints are reduced out of the pinocchio model (locked at ``finger_position``,
fully open by default), so configurations ``q`` hold only the arm joints: 7 for panda7,
8 for panda8 (the servo last). Jacobians are 6 x n, linear rows first, in pinocchio's
LOCAL_WORLD_ALIGNED convention: the velocity of the frame's origin and the angular
velocity, both expressed in world (base) axes.

Thread safety: the pinocchio Model is read only; each thread gets its own Data (OMPL's
PRM* checks states on a second thread), so a Robot may be shared freely.
"""

from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin

from chembt.robots import ik as _ik
from chembt.robots import urdf as _urdf

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# panda7 side-grasps a vessel upright on the table only with its wrist turned over (with
# joint 5 at 0, joint 6's limits let the flange reach horizontal pointing back at the base
# only): joint 5 near -2.5 rad, joint 2 forward, joint 1 ahead of the vessel's bearing.
# The other branches (joint 5 > 0, joint 5 near 0, joint 2 back) are not joined to this
# one by any upright path within the joint limits.
PANDA7_WRIST_TURNED_RAD = 1.5  # joint 5 beyond a quarter turn: the straight-wrist branches are others
PANDA7_SIDE_GRASP_SEED = np.array([1.794, 1.432, -1.233, -2.707, -2.693, 2.192, -1.116])  # at (0.5, 0, 0.2) m, yaw 0

FRAME_ALIASES = {"hand": "panda_hand"}


class Robot:
    """A Panda (panda7) or the paper's 8-DoF Panda with a wrist servo (panda8)."""

    def __init__(self, name: str, *, finger_position: float = 0.04):
        self.name = name
        self.urdf_path = _urdf.generate_urdf(name)
        self.finger_joint_names = list(_urdf.FINGER_JOINTS)
        self.finger_position = float(finger_position)
        self.joint_names = list(_urdf.ARM_JOINTS) + ([_urdf.SERVO_JOINT] if name == "panda8" else [])
        full = pin.buildModelFromUrdf(str(self.urdf_path))
        q_full = pin.neutral(full)
        locked = []
        for finger in self.finger_joint_names:
            jid = full.getJointId(finger)
            locked.append(jid)
            q_full[full.joints[jid].idx_q] = self.finger_position
        self.model = pin.buildReducedModel(full, locked, q_full)
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        if names != self.joint_names:
            raise RuntimeError(f"{name}: pinocchio joint order {names} differs from {self.joint_names}")
        servo = _urdf.SERVO
        extra = name == "panda8"
        self.lower = np.concatenate([_urdf.PANDA_LOWER, [servo.lower] if extra else []])
        self.upper = np.concatenate([_urdf.PANDA_UPPER, [servo.upper] if extra else []])
        self.velocity_limits = np.concatenate([_urdf.PANDA_VELOCITY, [servo.velocity] if extra else []])
        self.acceleration_limits = np.concatenate([_urdf.PANDA_ACCELERATION, [servo.acceleration] if extra else []])
        self.jerk_limits = np.concatenate([_urdf.PANDA_JERK, [servo.jerk] if extra else []])
        # flange down, elbow up, hand yaw aligned with the base axes (the usual Panda ready pose);
        # panda8's servo at 0 makes the gripper approach horizontally along +x.
        self.home = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398] + ([0.0] if extra else []))
        self._local = threading.local()
        self._frame_ids: dict[str, int] = {}

    # -- basics --------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        return len(self.joint_names)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, dof={self.dof}, urdf={str(self.urdf_path)!r})"

    def _data(self) -> pin.Data:
        """This thread's pinocchio Data."""
        data = getattr(self._local, "data", None)
        if data is None:
            data = self.model.createData()
            self._local.data = data
        return data

    def frame_id(self, frame: str) -> int:
        """pinocchio frame id of a named frame (``flange``, ``tcp``, ``hand`` or any URDF link)."""
        fid = self._frame_ids.get(frame)
        if fid is None:
            name = FRAME_ALIASES.get(frame, frame)
            if not self.model.existFrame(name):
                if frame == "grasped":
                    raise ValueError(
                        "frame 'grasped' is the TCP with a tool offset: pass frame='tcp', "
                        "tool=chembt.robots.T_tcp_grasped(radius)"
                    )
                raise ValueError(f"{self.name} has no frame {frame!r}")
            fid = self.model.getFrameId(name)
            self._frame_ids[frame] = fid
        return fid

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.dof,):
            raise ValueError(f"{self.name} configuration must have {self.dof} joints, got shape {q.shape}")
        return q

    # -- kinematics ------------------------------------------------------------------------
    def fk(self, q, frame: str = "tcp", tool: np.ndarray | None = None) -> np.ndarray:
        """World pose (4x4) of ``frame`` (times ``tool``, e.g. T_tcp_grasped) at configuration q."""
        data = self._data()
        fid = self.frame_id(frame)
        pin.forwardKinematics(self.model, data, self._q(q))
        M = pin.updateFramePlacement(self.model, data, fid).homogeneous
        return M if tool is None else M @ tool

    def jacobian(self, q, frame: str = "tcp", tool: np.ndarray | None = None) -> np.ndarray:
        """6 x n frame Jacobian, LOCAL_WORLD_ALIGNED (linear rows first) at frame (+ tool) origin."""
        data = self._data()
        fid = self.frame_id(frame)
        J = pin.computeFrameJacobian(self.model, data, self._q(q), fid, LWA)
        if tool is not None:
            offset = data.oMf[fid].rotation @ np.asarray(tool)[:3, 3]
            J = J.copy()
            J[:3] -= pin.skew(offset) @ J[3:]
        return J

    def manipulability(self, q, frame: str = "tcp", tool: np.ndarray | None = None) -> float:
        """Yoshikawa's manipulability sqrt(det(J J^T)) of the 6 x n frame Jacobian."""
        J = self.jacobian(q, frame, tool)
        return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))

    # -- configurations -----------------------------------------------------------------
    def random_configuration(self, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """A configuration drawn uniformly within the joint limits."""
        if not isinstance(rng, np.random.Generator):
            rng = np.random.default_rng(rng)
        return rng.uniform(self.lower, self.upper)

    def within_limits(self, q, tolerance: float = 1e-9) -> bool:
        """True when every joint is within its position limits (a plain bool)."""
        q = self._q(q)
        return bool(np.all(q >= self.lower - tolerance) and np.all(q <= self.upper + tolerance))

    def ik(
        self,
        target,
        frame: str = "tcp",
        q_seed=None,
        n_solutions: int = 1,
        objective: str = "pose",
        upright_tolerance: float | None = None,
        rng=None,
        timeout: float = 0.1,
        *,
        tool: np.ndarray | None = None,
        max_restarts: int | None = None,
        position_tolerance: float = _ik.POSITION_TOLERANCE_M,
        rotation_tolerance: float = _ik.ROTATION_TOLERANCE_RAD,
    ) -> list[np.ndarray]:
        """Up to ``n_solutions`` distinct joint configurations putting ``frame`` (+ ``tool``) at target.

        objective "pose" (ordered by distance to q_seed) or "manipulability" (best first).
        ``upright_tolerance`` (rad): only the target's position and z axis count, yaw free.
        An empty list means no solution within ``timeout`` (nominal seconds of effort, chembt.effort) / ``max_restarts``.
        ``rng``: the random restarts' generator or seed (None: seed 0, so that a call is the same on every run).
        """
        return _ik.solve(
            self,
            target,
            frame,
            tool=tool,
            q_seed=q_seed,
            n_solutions=n_solutions,
            objective=objective,
            upright_tolerance=upright_tolerance,
            rng=rng,
            timeout=timeout,
            max_restarts=max_restarts,
            position_tolerance=position_tolerance,
            rotation_tolerance=rotation_tolerance,
        )

    # -- side grasps ----------------------------------------------------------------------
    @property
    def side_grasp_branch_matters(self) -> bool:
        """Whether some side-grasp IK solutions are off the branch an upright carry can use
        (panda7); panda8's servo holds every side grasp with its wrist straight."""
        return self.dof == 7

    def side_grasp_seed(self, T_world_tcp: np.ndarray) -> np.ndarray:
        """An IK seed on the branch every side-grasp configuration is kept on (see
        :meth:`on_side_grasp_branch`): home for panda8 (its servo turns the hand
        horizontal), the turned-over wrist, swung to the target's bearing, for panda7."""
        if not self.side_grasp_branch_matters:
            return self.home.copy()
        seed = PANDA7_SIDE_GRASP_SEED.copy()
        seed[0] += float(np.arctan2(T_world_tcp[1, 3], T_world_tcp[0, 3]))
        return np.clip(seed, self.lower, self.upper)

    def on_side_grasp_branch(self, q) -> bool:
        """Whether ``q`` is on the IK branch side grasps are kept on: a vessel carried upright
        can only move between configurations of one branch, so its lift, pour and placement
        configurations must all be on it. Every configuration is, for panda8."""
        if not self.side_grasp_branch_matters:
            return True
        q = self._q(q)
        return bool(q[4] < -PANDA7_WRIST_TURNED_RAD and q[1] > 0.0)

    def limit_margin(self, q) -> float:
        """The least distance (rad) of any joint of ``q`` to its limits."""
        q = self._q(q)
        return float(np.min(np.minimum(q - self.lower, self.upper - q)))

    def tilt(self, q, frame: str = "tcp", tool: np.ndarray | None = None) -> float:
        """Angle (rad) between the frame's z axis and the world's vertical."""
        z = self.fk(q, frame, tool)[:3, 2]
        return float(np.arccos(np.clip(z[2], -1.0, 1.0)))
