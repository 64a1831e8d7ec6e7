"""Inverse kinematics: damped least squares with joint limits and random restarts.

The paper used TRAC-IK; this is the same idea on pinocchio. From a seed (the caller's, then
the robot's home, then uniformly random configurations) a Levenberg-Marquardt step
``dq = J^T (J J^T + lambda^2 I)^-1 e`` is taken on the world-frame pose error, projected onto
the joint limits after every step; a restart that stalls or runs out of iterations is
abandoned for a fresh random seed (TRAC-IK's random restarts). Solutions are collected
until enough *distinct* ones are found or the time is up. Time is nominal effort
(chembt.effort: each iteration is charged), so the same rng finds the same solutions on a
loaded machine.

Objectives:

* ``"pose"``: reach the pose exactly; solutions ordered by their distance to the seed.
* ``"manipulability"``: reach the pose, then climb Yoshikawa's manipulability
  ``sqrt(det(J J^T))`` in the task's null space (the self-motion of the redundant arm),
  keeping the pose, for as long as the timeout allows; solutions ordered best first. The
  paper uses this for transport moves.
* ``upright_tolerance=t``: the target's z axis is the direction the frame's z axis must
  point in (a vessel's up axis, vertical), its yaw about that axis is free, and the
  position is exact. The solver drives the tilt to zero (five task rows: position and
  the two tilt directions) and accepts a result whose tilt is within ``t``.

All solutions respect the joint limits exactly (they are clipped into them).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from chembt import effort

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

DEFAULT_IK_SEED = 0  # the random restarts of a call that gives no rng: the same on every run
POSITION_TOLERANCE_M = 1e-6
ROTATION_TOLERANCE_RAD = 1e-6
DISTINCT_RAD = 0.1  # two solutions closer than this (joint-space norm) are the same
MAX_ITERATIONS = 60
MAX_STEP_RAD = 0.6
DAMPING = 1e-3
DAMPING_PER_ERROR = 0.05  # Levenberg-Marquardt: lambda^2 = DAMPING^2 + this * |e|^2
ABORT_AFTER, ABORT_ERROR = 15, 1e-2  # a descent this far off after 15 iterations rarely arrives


def _rotation_error(R: np.ndarray, R_target: np.ndarray) -> np.ndarray:
    """World-frame rotation vector that turns R into R_target."""
    return pin.log3(R_target @ R.T)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors; numpy's np.cross costs tens of microseconds for one pair."""
    return pin.skew(a) @ b


_X, _Y = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
# the three generators of 3x3 skew matrices, so that skew(v) = v @ _SKEW reshaped
_SKEW = np.array([pin.skew(e) for e in np.eye(3)]).reshape(3, 9)


def _tilt_error(a: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, float]:
    """World-frame rotation vector turning axis a onto axis d, and the angle between them."""
    cross = _cross(a, d)
    s = math.sqrt(cross @ cross)
    angle = math.atan2(s, float(a @ d))
    if s < 1e-12:
        if angle < 1.0:
            return np.zeros(3), angle
        # antiparallel: any perpendicular axis
        perp = _cross(a, _X if abs(a[0]) < 0.9 else _Y)
        return perp / math.sqrt(perp @ perp) * angle, angle
    return cross / s * angle, angle


def _null_space(Jt: np.ndarray) -> np.ndarray:
    """The projector onto the task Jacobian's null space: joint motions that keep the task (the arm's self-motion)."""
    n = Jt.shape[1]
    return np.eye(n) - Jt.T @ np.linalg.solve(Jt @ Jt.T + 1e-9 * np.eye(len(Jt)), Jt)


class IKProblem:
    """One IK query bound to a robot's model and the calling thread's pinocchio Data."""

    def __init__(
        self,
        robot,
        target,
        frame,
        tool,
        upright_tolerance,
        position_tolerance=POSITION_TOLERANCE_M,
        rotation_tolerance=ROTATION_TOLERANCE_RAD,
    ):
        self.robot = robot
        self.model = robot.model
        self.data = robot._data()
        self.fid = robot.frame_id(frame)
        self.target = np.asarray(target, dtype=float)
        if self.target.shape != (4, 4):
            raise ValueError(f"IK target must be a 4x4 homogeneous transform, got shape {self.target.shape}")
        if not np.all(np.isfinite(self.target)):
            raise ValueError("IK target holds NaN or infinite values")
        R = self.target[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError("IK target's rotation is not a rotation matrix (orthonormal, determinant +1)")
        self.tool = None if tool is None else np.asarray(tool, dtype=float)
        self.upright = upright_tolerance
        self.lower = robot.lower
        self.upper = robot.upper
        self.ptol = position_tolerance
        self.rtol = rotation_tolerance
        self.p_target = self.target[:3, 3]
        self.R_target = self.target[:3, :3]
        self.axis_target = self.target[:3, 2] / np.linalg.norm(self.target[:3, 2])

    # -- kinematics of the controlled frame ---------------------------------------------
    def pose_and_jacobian(self, q):
        effort.charge("ik")
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.fid)
        J = pin.getFrameJacobian(self.model, self.data, self.fid, LWA)
        M = self.data.oMf[self.fid]
        R = M.rotation
        p = M.translation
        if self.tool is not None:
            offset = R @ self.tool[:3, 3]
            p = p + offset
            R = R @ self.tool[:3, :3]
            J = J.copy()
            J[:3] -= pin.skew(offset) @ J[3:]
        return R, p, J

    def error(self, R, p, J):
        """Task error, task Jacobian, position error norm, orientation error (rad)."""
        e_p = self.p_target - p
        if self.upright is None:
            e_r = _rotation_error(R, self.R_target)
            e = np.concatenate([e_p, e_r])
            return e, J, math.sqrt(e_p @ e_p), math.sqrt(e_r @ e_r)
        a = R[:, 2]
        e_r, angle = _tilt_error(a, self.axis_target)
        # the two directions perpendicular to the frame's axis: rotation about the axis is free
        u = _cross(a, _X if abs(a[0]) < 0.9 else _Y)
        u /= math.sqrt(u @ u)
        v = _cross(a, u)
        B = np.stack([u, v])
        e = np.concatenate([e_p, B @ e_r])
        Jt = np.vstack([J[:3], B @ J[3:]])
        return e, Jt, math.sqrt(e_p @ e_p), angle

    def converged(self, perr, rerr) -> bool:
        return perr < self.ptol and rerr < self.rtol

    def acceptable(self, perr, rerr) -> bool:
        if self.upright is not None:
            return perr < self.ptol and rerr <= self.upright
        return self.converged(perr, rerr)

    # -- one damped least-squares descent ------------------------------------------------
    def descend(self, q, max_iterations=MAX_ITERATIONS):
        """Iterate from q; return (q, ok) where ok says the pose was reached.

        Levenberg-Marquardt damping grows with the squared error (big, cautious steps far
        away, Gauss-Newton close in); a joint that the step would push through its limit
        is taken out of that step (its Jacobian column zeroed) so the others make up for
        it instead of the step being cut short by clipping; a descent still far from the
        target after ``ABORT_AFTER`` iterations, or not improving, gives way to a restart.
        """
        best = np.inf
        stall = 0
        perr = rerr = np.inf
        lower, upper = self.lower, self.upper
        for k in range(max_iterations):
            R, p, J = self.pose_and_jacobian(q)
            e, Jt, perr, rerr = self.error(R, p, J)
            if self.converged(perr, rerr):
                return q, True
            norm = perr + rerr
            if k == ABORT_AFTER and norm > ABORT_ERROR:
                break
            if norm < best * 0.98:
                best = norm
                stall = 0
            else:
                stall += 1
                if stall >= 6:
                    break
            damping = DAMPING**2 + DAMPING_PER_ERROR * float(e @ e)
            dq = self._step(Jt, e, damping)
            q_new = q + dq
            blocked = (q_new < lower) | (q_new > upper)
            if blocked.any():
                Jt = Jt.copy()
                Jt[:, blocked] = 0.0
                dq = self._step(Jt, e, damping)
            step = np.abs(dq).max()
            if step > MAX_STEP_RAD:
                dq *= MAX_STEP_RAD / step
            q = np.clip(q + dq, lower, upper)
        R, p, J = self.pose_and_jacobian(q)
        _, _, perr, rerr = self.error(R, p, J)
        return q, self.acceptable(perr, rerr)

    @staticmethod
    def _step(Jt, e, damping):
        A = Jt @ Jt.T
        A.flat[:: len(A) + 1] += damping
        return Jt.T @ np.linalg.solve(A, e)

    # -- manipulability in the null space -----------------------------------------------
    def manipulability(self, q) -> float:
        return self.robot.manipulability(q, frame=self.robot.model.frames[self.fid].name, tool=self.tool)

    @staticmethod
    def manipulability_gradient(J: np.ndarray) -> tuple[float, np.ndarray]:
        """Yoshikawa's w = sqrt(det(J J^T)) and its exact gradient in q, from the 6 x n Jacobian.

        d w / d q_i = w trace(J^+ dJ/dq_i), with the serial chain's Jacobian derivative in
        closed form (columns [v_j; z_j] at the frame's point, world axes): for i <= j,
        dz_j = z_i x z_j and dv_j = z_i x v_j; for i > j, dz_j = 0 and dv_j = z_j x v_i.
        One pass instead of n extra Jacobians by finite differences.
        """
        n = J.shape[1]
        A = J @ J.T
        w = math.sqrt(max(np.linalg.det(A), 0.0))
        M = np.linalg.solve(A, J)  # (J^+)^T
        V, Z = J[:3], J[3:]
        skew_z = (Z.T @ _SKEW).reshape(n, 3, 3)  # skew(z_i)
        skew_v = (V.T @ _SKEW).reshape(n, 3, 3)
        upstream = np.triu(np.ones((n, n), dtype=bool))[:, None, :]  # [i, :, j]: i <= j
        dV = np.where(upstream, skew_z @ V, -(skew_v @ Z))  # [i, :, j]: z_i x v_j, or z_j x v_i
        dZ = np.where(upstream, skew_z @ Z, 0.0)  # z_i x z_j
        grad = w * (np.einsum("ikj,kj->i", dV, M[:3]) + np.einsum("ikj,kj->i", dZ, M[3:]))
        return w, grad

    def raise_manipulability(self, q, iterations=8, budget: effort.Budget | None = None):
        """Gradient ascent on manipulability projected into the task's null space (until ``budget`` is spent)."""
        w = self.manipulability(q)
        alpha = 0.3
        for _ in range(iterations):
            if budget is not None and budget.exhausted():
                break
            R, p, J = self.pose_and_jacobian(q)
            _, Jt, _, _ = self.error(R, p, J)
            w, grad = self.manipulability_gradient(J)
            direction = _null_space(Jt) @ grad
            norm = math.sqrt(direction @ direction)
            if norm < 1e-9:
                break
            q_new = np.clip(q + alpha * direction / norm, self.lower, self.upper)
            q_new, ok = self.descend(q_new, max_iterations=20)
            w_new = self.manipulability(q_new) if ok else -1.0
            if ok and w_new > w:
                q, w = q_new, w_new
                alpha = min(alpha * 1.5, 0.5)
            else:
                alpha *= 0.5
                if alpha < 1e-3:
                    break
        return q, self.manipulability(q)


def free_joint(
    robot,
    q,
    target,
    joint: int,
    room_rad: float,
    frame="tcp",
    *,
    tool=None,
    step_rad=0.2,
    max_steps=30,
):
    """``q`` moved along the arm's self-motion (the pose at ``target`` kept) until joint
    ``joint`` is ``room_rad`` from its limits, or as far towards that as the self-motion
    goes. Why: a 7-joint arm holding a vessel upright keeps it level with its last joint
    while the arm moves, so a configuration that leaves that joint at its limit makes the
    upright carry from (or to) it hard, though another point of the same self-motion holds
    the same pose with the joint free. Returns ``q`` itself when it already has the room or no step
    gains any; a step that would leave another joint less room than it had (or than
    ``room_rad``) is refused. Each step is charged as IK effort (chembt.effort)."""
    problem = IKProblem(robot, target, frame, tool, None)
    q = np.clip(robot._q(q), problem.lower, problem.upper)
    lower, upper = problem.lower, problem.upper
    mid = 0.5 * (lower[joint] + upper[joint])

    def room(x):
        return min(x[joint] - lower[joint], upper[joint] - x[joint])

    def others_room(x):
        return float(np.delete(joint_room(robot, x), joint).min())

    for _ in range(max_steps):
        if room(q) >= room_rad:
            break
        R, p, J = problem.pose_and_jacobian(q)
        _, Jt, _, _ = problem.error(R, p, J)
        # the self-motion that turns the joint towards mid-range
        direction = _null_space(Jt)[:, joint] * (1.0 if mid > q[joint] else -1.0)
        norm = math.sqrt(direction @ direction)
        if norm < 1e-9:
            break
        q_new, ok = problem.descend(np.clip(q + step_rad * direction / norm, lower, upper), max_iterations=20)
        if not ok or room(q_new) <= room(q) + 1e-3 or others_room(q_new) < min(others_room(q), room_rad):
            break
        q = q_new
    return q


def joint_room(robot, q) -> np.ndarray:
    """Each joint's distance (rad) to the nearer of its limits."""
    return np.minimum(q - robot.lower, robot.upper - q)


def widen_room(
    robot,
    q,
    target,
    room_rad: float,
    frame="tcp",
    *,
    tool=None,
    step_rad=0.15,
    max_steps=30,
    softness_rad=0.05,
):
    """``q`` moved along the arm's self-motion (the pose at ``target`` kept) until every joint is
    ``room_rad`` from its limits, or until its least room grows no more. Why: a 7-joint arm
    reaching far and low for a side grasp holds it with the shoulder (joint 2) and the turned-over
    wrist (joint 5) both near their limits at the IK seed's end of the self-motion, and an upright
    carry to or from such a configuration is rarely found, though the same pose is held elsewhere
    on the self-motion with both joints free (the paper bench's balance 4 cm further out: 0.0-0.1
    rad at the first solutions, 0.22 rad at the best). The ascent climbs a soft minimum of the
    joints' room (the tightest joints weigh most, so two joints that trade room are balanced)
    and keeps a step only where the least room grew. Returns ``q`` itself when no step gains.
    Each step is charged as IK effort (chembt.effort)."""
    problem = IKProblem(robot, target, frame, tool, None)
    lower, upper = problem.lower, problem.upper
    q = np.clip(robot._q(q), lower, upper)
    least = float(joint_room(robot, q).min())
    step = step_rad
    for _ in range(max_steps):
        if least >= room_rad or step < 0.01:
            break
        room = joint_room(robot, q)
        towards_mid = np.where(q - lower < upper - q, 1.0, -1.0)
        gradient = np.exp(-(room - least) / softness_rad) * towards_mid  # of -softness * log(sum(exp(-room/softness)))
        R, p, J = problem.pose_and_jacobian(q)
        _, Jt, _, _ = problem.error(R, p, J)
        direction = _null_space(Jt) @ gradient
        norm = math.sqrt(direction @ direction)
        if norm < 1e-9:
            break
        q_new, ok = problem.descend(np.clip(q + step * direction / norm, lower, upper), max_iterations=20)
        gained = float(joint_room(robot, q_new).min()) if ok else -1.0
        if gained > least + 1e-3:
            q, least = q_new, gained
        else:
            step *= 0.5
    return q


def solve(
    robot,
    target,
    frame="tcp",
    *,
    tool=None,
    q_seed=None,
    n_solutions=1,
    objective="pose",
    upright_tolerance=None,
    rng=None,
    timeout=0.1,
    max_restarts=None,
    position_tolerance=POSITION_TOLERANCE_M,
    rotation_tolerance=ROTATION_TOLERANCE_RAD,
):
    """Solve IK for ``robot``; see :meth:`chembt.robots.Robot.ik`."""
    if objective not in ("pose", "manipulability"):
        raise ValueError(f"unknown IK objective {objective!r}: expected 'pose' or 'manipulability'")
    if n_solutions < 1:
        raise ValueError("n_solutions must be at least 1")
    if not isinstance(rng, np.random.Generator):
        # no rng given: seed 0, never the OS's entropy; a run's close look (perception) and a grasp's
        # re-solve (pick) gave two runs of one seed different motions, and a different result
        rng = np.random.default_rng(DEFAULT_IK_SEED if rng is None else rng)
    problem = IKProblem(robot, target, frame, tool, upright_tolerance, position_tolerance, rotation_tolerance)
    # manipulability: gather a few more candidates than asked for, keep the best
    wanted = n_solutions if objective == "pose" else max(n_solutions, 4)
    seeds = []
    if q_seed is not None:
        seeds.append(np.clip(robot._q(q_seed), robot.lower, robot.upper))
    seeds.append(robot.home.copy())
    budget = effort.Budget(timeout)  # nominal seconds of effort, not wall time (chembt.effort)
    solutions: list[np.ndarray] = []
    attempts = 0
    while len(solutions) < wanted:
        if max_restarts is not None and attempts > max_restarts:
            break
        if attempts > 0 and budget.exhausted():
            break
        q0 = seeds[attempts] if attempts < len(seeds) else robot.random_configuration(rng)
        attempts += 1
        q, ok = problem.descend(q0)
        if not ok:
            continue
        if all(np.linalg.norm(q - s) > DISTINCT_RAD for s in solutions):
            solutions.append(q)
    if objective == "manipulability":
        # the climb shares the timeout: each candidate gets an equal part of what is left
        scored = []
        for k, q in enumerate(solutions):
            scored.append(problem.raise_manipulability(q, budget=budget.share(len(solutions) - k)))
        scored.sort(key=lambda item: -item[1])
        unique: list[np.ndarray] = []
        for q, _ in scored:
            if all(np.linalg.norm(q - s) > DISTINCT_RAD for s in unique):
                unique.append(q)
        return unique[:n_solutions]
    if q_seed is not None:
        seed = np.asarray(q_seed, dtype=float)
        solutions.sort(key=lambda q: float(np.linalg.norm(q - seed)))
    return solutions[:n_solutions]
