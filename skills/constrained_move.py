"""constrained_move: follow the plan's timed motion (upright when carrying liquid), replan when it fails.

Implements the PDDL action ``move``. The trajectory comes from the plan (OMPL on the
upright-constrained space when the held vessel has liquid in it, free otherwise, timed
by Ruckig). While following, the joint states are checked against the trajectory every
tick; a tracking error stops the arm and fails the skill, and the Retry around it asks
for a new plan from where the arm is now to the same goal, under the same constraint.

:class:`MotionSkill` is the shared engine of the motion skills: a phase before the
motion, the motion, a phase after it, and an optional second motion (pick: approach,
close, lift; place: descend, open, retreat). A retry resumes where the last attempt
got to: a pick that holds its vessel only redoes the lift, it never lets go to start over.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from chembt.bt.following import Follower, TrackingError, replan_trajectory, starts_here
from chembt.bt.skill import Param, PddlBinding, Skill, SkillManifest

PHASES = ("before", "move", "after", "move2", "done")


class MotionSkill(Skill):
    """before -> trajectory -> after -> second trajectory; each phase ticked until done."""

    attempts = 3
    second_trajectory_param: str | None = None  # the argument holding the second motion

    def __init__(self, name, args=None, context=None, trajectory=None, remap=None):
        super().__init__(name, args, context, trajectory, remap=remap)
        self.second = self.args.get(self.second_trajectory_param) if self.second_trajectory_param else None
        self.reached = "before"  # the furthest phase finished, kept across attempts
        self._retrying = False

    def initialise(self) -> None:
        self.phase = self.resume_phase() if self._retrying else "before"
        self._retrying = False
        self.follower: Follower | None = None
        self.feedback_message = ""
        self.progress = None

    def resume_phase(self) -> str:
        """Where a retry starts (subclasses: after a grasp that holds, only the second motion)."""
        return "before"

    # hooks ---------------------------------------------------------------------------
    def before_motion(self) -> Status:
        return Status.SUCCESS

    def after_motion(self) -> Status:
        return Status.SUCCESS

    # engine ----------------------------------------------------------------------------
    def update(self) -> Status:
        while True:
            if self.phase == "before":
                status = self.before_motion()
            elif self.phase == "move":
                status = self._follow("trajectory")
            elif self.phase == "after":
                status = self.after_motion()
            elif self.phase == "move2":
                status = self._follow("second")
            else:
                return Status.SUCCESS
            if status != Status.SUCCESS:
                return status
            self.reached = self.phase
            self.phase = PHASES[PHASES.index(self.phase) + 1]
            self.follower = None

    def _follow(self, attribute: str) -> Status:
        trajectory = getattr(self, attribute)
        if trajectory is None:
            return Status.SUCCESS
        arm = self.backend.arm
        if self.follower is None:
            if not starts_here(arm, trajectory):
                if not self._replan(attribute, "the arm is not at the start of the planned motion"):
                    self.feedback_message = f"the arm is not at the start of the planned motion; {self.feedback_message}"
                    return Status.FAILURE
                trajectory = getattr(self, attribute)
            self.follower = Follower(arm, self.context.clock, trajectory)
            self.follower.start()
            self.event("motion_start", duration_s=trajectory.duration, samples=len(trajectory),
                       constrained=bool(trajectory.meta.get("constrained", False)), which=attribute)
        try:
            done = self.follower.poll()
        except TrackingError as exc:
            arm.stop()
            self.feedback_message = f"tracking lost: {exc}"
            self.event("motion_failed", reason=str(exc))
            return Status.FAILURE
        self.progress = self.follower.progress()
        if not done:
            self.feedback_message = f"moving {self.follower.elapsed():.1f} of {trajectory.duration:.1f} s"
            return Status.RUNNING
        self.event("motion_done", duration_s=self.follower.elapsed(), which=attribute)
        self.feedback_message = f"moved in {self.follower.elapsed():.1f} s"
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.follower is not None and self.backend.arm.is_following():
            self.backend.arm.stop()  # interrupted (timeout, halt): do not leave the arm moving

    def time_limit(self) -> float | None:
        """Twice the motions' durations, plus time for the gripper and for settling."""
        motions = [t for t in (self.trajectory, self.second) if t is not None]
        if not motions:
            return None
        return 2.0 * sum(t.duration for t in motions) + 15.0

    def replan_goal(self, attribute: str):
        """The configuration to reach when replanning (None: the trajectory's own end)."""
        return None

    def replan(self, reason: str = "") -> bool:
        """Before another attempt: plan again the motion the next attempt starts with."""
        self._retrying = True
        attribute = "second" if self.resume_phase() == "move2" else "trajectory"
        return self._replan(attribute, reason)

    def _replan(self, attribute: str, reason: str) -> bool:
        trajectory = getattr(self, attribute)
        if trajectory is None or self.backend is None:
            return False
        new, message = replan_trajectory(self.context, trajectory, goal=self.replan_goal(attribute))
        self.event("replan", reason=reason, ok=new is not None, message=message, which=attribute)
        if new is None:
            self.feedback_message = message
            return False
        setattr(self, attribute, new)
        self.follower = None
        return True


class ConstrainedMove(MotionSkill):
    manifest = SkillManifest(
        name="constrained_move",
        description="follow the planned motion, keeping a held vessel upright when it carries liquid",
        parameters={
            "from": Param("json", "the configuration the motion starts at (planner data)", default=None),
            "to": Param("json", "the configuration it ends at (planner data)", default=None),
            "constrained": Param("bool", "keep the held vessel upright", default=False),
            "holding": Param("json", "what the gripper holds during the motion, if anything", default=None),
            "tolerance_rad": Param("angle", "largest tilt of the held vessel", default=0.1, minimum=0.0, maximum=np.pi / 2),
        },
        requires=("arm", "planner"),
        pddl_action="move",
        pddl=PddlBinding(args={"from": "?q1", "to": "?q2", "constrained": "?t.constrained", "holding": "?t.holding"},
                         trajectory="?t.trajectory"),
    )
