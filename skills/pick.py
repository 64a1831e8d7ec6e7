"""pick: open, approach along the planned motion, close on the vessel, check the grasp, lift.

The compiler wraps it in RefineBeforeGrasp (the vessel's pose is refreshed from close by
and the approach replanned when it moved) inside a Retry (a missed grasp opens the
fingers, replans and tries again). The grasp is judged from what the gripper reports:
fingers that stopped on an object (``holding``), not closed to nothing. A missed grasp
opens the hand and backs off along the approach, so the next attempt starts clear of
the vessel.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from chembt.bt.following import Follower, TrackingError, attach_held, concatenate, set_vessel_pose
from chembt.bt.belief import SCENE_PORT, SceneBelief, current
from chembt.bt.skill import Param, PddlBinding, Port, SkillManifest
from chembt.motion.trajectory import joint_line, reversed_trajectory
from skills.constrained_move import MotionSkill


GRASP_PARAMETERS = {
    "pose": Param("json", "the vessel's pose the grasp was planned for (planner data)", default=None),
    "grasp": Param("json", "the side grasp (planner data)", default=None),
    "q_pre": Param("list", "the pre-grasp configuration", default=None),
    "q_grasp": Param("list", "the grasp configuration", default=None),
    "q_lift": Param("list", "the configuration after the lift", default=None),
    "T_world_tcp": Param("pose", "the TCP pose at the grasp", default=None),
}


GRASP_BINDING = {"vessel": "?v", "pose": "?p", "grasp": "?g", "q_pre": "?t.q_pre", "q_grasp": "?t.q_grasp",
                 "q_lift": "?t.q_lift", "T_world_tcp": "?t.T_world_tcp"}
"""How the PDDL pick and place (?v ?p ?g ?qpre ?qlift ?t) bind onto GRASP_PARAMETERS (?t: the planner's PickPath)."""

HOLDING_PORT = Port("/holding", str, "the vessel in the hand (None: empty)")

SETTLE_S = 0.05  # the fingers must be still this long before a grasp is judged missed


class Pick(MotionSkill):
    grasps = "vessel"
    second_trajectory_param = "lift_trajectory"
    manifest = SkillManifest(
        name="pick",
        description="grasp a vessel from the side after the planned approach",
        parameters=dict(
            vessel=Param("vessel", "the vessel to grasp"),
            lift_trajectory=Param("trajectory", "the lift after the grasp", default=None),
            **GRASP_PARAMETERS,
        ),
        requires=("arm", "gripper"),
        inputs={"scene": SCENE_PORT},
        outputs={"holding": HOLDING_PORT, "scene": SCENE_PORT},
        pddl_action="pick",
        pddl=PddlBinding(args={**GRASP_BINDING, "lift_trajectory": "?t.lift"}, trajectory="?t.approach"),
    )

    def __init__(self, name, args=None, context=None, trajectory=None, remap=None):
        super().__init__(name, args, context, trajectory, remap=remap)
        planned = self.args.get("pose")
        self.planned_pose = _pose_of(planned) if planned is not None else _believed(current(self.key("scene")), self.context, self.args["vessel"])

    def before_motion(self) -> Status:
        gripper = self.backend.gripper
        if not getattr(self, "_opening", False):
            gripper.open()
            self._opening = True
            self.feedback_message = "opening the gripper"
        if gripper.is_moving():
            return Status.RUNNING
        self._opening = False
        self._closing = False
        return Status.SUCCESS

    def after_motion(self) -> Status:
        gripper = self.backend.gripper
        vessel = self.args["vessel"]
        if not self._closing:
            gripper.close()
            self._closing = True
            self.feedback_message = f"closing on {vessel}"
            return Status.RUNNING
        if gripper.is_moving():
            self._still_since = None
            return Status.RUNNING
        if self._still_since is None:  # judge the grasp only once the fingers have settled
            self._still_since = self.now()
        if self.now() - self._still_since < SETTLE_S and not gripper.holding():
            return Status.RUNNING
        if gripper.holding():
            self.set("holding", vessel)
            remember_hold(self.context, self.get("scene"), vessel, self.backend.arm.joint_state().positions, self.planned_pose)
            attach_held(self.context, vessel, self.args.get("grasp") if isinstance(self.args.get("grasp"), dict) else None)
            self.feedback_message = f"holding {vessel} (fingers at {gripper.width() * 1000:.1f} mm)"
            self.event("grasp_check", vessel=vessel, ok=True, width_m=gripper.width())
            return Status.SUCCESS
        if self._backing_off is None:
            self._miss = f"grasp of {vessel} missed: fingers closed to {gripper.width() * 1000:.1f} mm"
            self.event("grasp_check", vessel=vessel, ok=False, width_m=gripper.width())
            gripper.open()  # let go of whatever was half-caught
            self.feedback_message = f"{self._miss}; backing off along the approach"
            self._backing_off = Follower(self.backend.arm, self.context.clock, reversed_trajectory(self.trajectory)) if self.trajectory is not None else None
            if self._backing_off is not None:
                self._backing_off.start()
            return Status.RUNNING if self._backing_off is not None else self._missed()
        try:
            done = self._backing_off.poll()
        except TrackingError as exc:
            self.backend.arm.stop()
            self._miss += f"; backing off failed: {exc}"
            return self._missed()
        return self._missed() if done and not gripper.is_moving() else Status.RUNNING

    def _missed(self) -> Status:
        """Back at the approach's start with the hand open: the next attempt can start from here."""
        self._backing_off = None
        self.feedback_message = self._miss
        return Status.FAILURE

    def initialise(self) -> None:
        super().initialise()
        self._opening = False
        self._closing = False
        self._backing_off = None
        self._miss = ""
        self._still_since = None

    def resume_phase(self) -> str:
        """Holding the vessel already (the lift failed): only the lift is tried again."""
        if self.reached in ("after", "move2") and self.backend.gripper.holding():
            return "move2"
        return "before"

    def _replan(self, attribute: str, reason: str) -> bool:
        if attribute != "trajectory":
            return super()._replan(attribute, reason)
        ok, message = self._replan_approach()
        self.event("replan", reason=reason, ok=ok, message=message, which=attribute)
        if not ok:
            self.feedback_message = message
        return ok

    def _replan_approach(self) -> tuple[bool, str]:
        """A new way to the grasp: free motion to the pre-grasp, then the straight approach.

        When perception saw the vessel somewhere else than the plan assumed, the pre-grasp,
        grasp and lift configurations move with it (the same grasp on the vessel where it
        is now, by IK seeded with the planned ones) and the planner's scene is updated.
        """
        from chembt.motion.timing import TimingError, time_path

        robot, planner, vessel = self.context.robot, self.context.planner, self.args["vessel"]
        if self.trajectory is None:
            return False, "no approach to replan"
        if planner is None or robot is None:
            return False, "no motion planner in this run"
        q_pre, q_grasp = self.trajectory.positions[0].copy(), self.trajectory.positions[-1].copy()
        q_lift = None if self.second is None else self.second.positions[-1].copy()
        believed = _believed(self.get("scene"), self.context, vessel)
        # a side grasp of a cylinder holds at any turn about its axis: only where it stands (and whether it
        # tilted) moves the grasp, not how its tag is turned (a vessel the robot set down, seen again)
        moved = believed is not None and self.planned_pose is not None and _shifted(_untwisted(believed), _untwisted(self.planned_pose))
        if moved:
            shift = _untwisted(believed) @ np.linalg.inv(_untwisted(self.planned_pose))
            moved_qs = []
            for q in (q_pre, q_grasp, q_lift):
                if q is None:
                    moved_qs.append(None)
                    continue
                solutions = robot.ik(shift @ robot.fk(q, "tcp"), "tcp", q_seed=q, n_solutions=1)
                if not solutions:
                    return False, f"no IK for the grasp of {vessel} where it is now"
                moved_qs.append(np.asarray(solutions[0], dtype=float))
            q_pre, q_grasp, q_lift = moved_qs
            set_vessel_pose(planner, self.context.lab, vessel, believed)
        if moved:
            blocked = _blocked(planner, joint_line(q_pre, q_grasp, step_rad=0.02), vessel)
            if blocked:
                return False, f"the approach to {vessel} where it is now meets {blocked}"
        q_now = np.asarray(self.backend.arm.joint_state().positions, dtype=float)
        meta = dict(self.trajectory.meta, replanned=True)
        try:
            approach = time_path(robot, joint_line(q_pre, q_grasp), meta=meta)
            lift = None
            if q_lift is not None and moved:
                lift = time_path(robot, joint_line(q_grasp, q_lift), carrying_liquid=bool(self.second.meta.get("carrying_liquid", False)),
                                 meta=dict(self.second.meta, replanned=True))
        except TimingError as exc:
            return False, f"could not time the new approach: {exc}"
        if np.max(np.abs(q_now - q_pre)) > 1e-3:
            result = planner.plan_to_config(q_now, q_pre, constrained=False)
            if not result.ok:
                return False, f"no way to the pre-grasp of {vessel} ({getattr(result.reason, 'value', result.reason)}): {result.message}"
            approach = concatenate(result.trajectory, approach)
        self.trajectory = approach
        if lift is not None:
            self.second = lift
        if moved:
            self.planned_pose = believed
        self.follower = None
        return True, "replanned: " + ("moved grasp, " if moved else "") + f"{approach.duration:.1f} s to the grasp"


def _T_world_tcp(context, q) -> np.ndarray | None:
    """The hand's pose at ``q`` (None without a robot model that fits the arm's joints)."""
    robot, q = context.robot, np.asarray(q, dtype=float)
    if robot is None or q.shape != (robot.dof,):
        return None
    lab = context.lab
    base = lab.robot.base if lab is not None and getattr(lab, "robot", None) is not None else np.eye(4)
    return base @ robot.fk(q, "tcp")


def remember_hold(context, belief: SceneBelief | None, vessel_id: str, q, planned_pose) -> None:
    """The belief that the hand holds the vessel, where it sits in the TCP frame (from where it was believed
    to stand: seen or placed, else where the grasp was planned), for :func:`placed_pose`."""
    if belief is None:
        return
    seen = belief.source(vessel_id) not in (None, "layout")
    believed = belief.pose(vessel_id) if seen else planned_pose
    T_tcp = _T_world_tcp(context, q)
    if believed is None or T_tcp is None:
        return
    belief.hold(vessel_id, np.linalg.inv(T_tcp) @ np.asarray(believed, dtype=float), context.now(), "grasp")


def placed_pose(context, belief: SceneBelief | None, vessel_id: str, q, planned_pose) -> np.ndarray | None:
    """Where a vessel stands once the hand let go at ``q``: the planned spot, turned as the hand turned it
    (its tag faces where it faces now, for the next look at it). The hand's belief is released."""
    held = belief.release(vessel_id) if belief is not None else None
    if planned_pose is None:
        return None
    pose = np.asarray(planned_pose, dtype=float).copy()
    T_tcp = _T_world_tcp(context, q)
    if held is None or T_tcp is None:
        return pose
    R = (T_tcp @ held.in_tcp)[:3, :3]
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    c, s = np.cos(yaw), np.sin(yaw)
    pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    return pose


def _blocked(planner, states, vessel_id: str) -> str | None:
    """What the hand meets along ``states`` other than the vessel it closes on (None: nothing)."""
    world = getattr(planner, "world", None)
    if world is None:
        return None
    for q in states:
        for pair in world.contacts(q):
            if vessel_id not in pair:
                return " and ".join(pair)
    return None


def _untwisted(pose) -> np.ndarray:
    """The pose without its turn about its own axis (the axis kept): what a side grasp of a cylinder depends on."""
    pose = np.asarray(pose, dtype=float)
    z = pose[:3, 2] / np.linalg.norm(pose[:3, 2])
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[0]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    out = np.eye(4)
    out[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    out[:3, 3] = pose[:3, 3]
    return out


def _shifted(a, b, position_m: float = 0.002, angle_rad: float = 0.02) -> bool:
    """Whether two poses differ by more than perception's noise."""
    if np.linalg.norm(a[:3, 3] - b[:3, 3]) > position_m:
        return True
    cos = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return bool(np.arccos(np.clip(cos, -1.0, 1.0)) > angle_rad)


def _pose_of(data):
    """A 4x4 from the planner's pose data (a matrix, or a dict holding one under "T")."""
    if isinstance(data, dict):
        data = data.get("T", data.get("pose", data.get("matrix")))
    try:
        pose = np.asarray(data, dtype=float).reshape(4, 4)
    except (TypeError, ValueError):
        return None
    return pose


def _believed(belief: SceneBelief | None, context, vessel_id):
    """Where the vessel is believed to stand: the run's belief, else the layout."""
    pose = belief.pose(vessel_id) if belief is not None else None
    if pose is not None:
        return pose
    lab = context.lab
    if lab is not None and vessel_id in lab.vessels:
        return np.asarray(lab.vessels[vessel_id].pose, dtype=float)
    return None
