"""constrained_move: follow the plan's timed motion (upright when carrying liquid), replan when it fails.

Implements the PDDL action ``move``. The trajectory comes from the plan (OMPL on the
upright-constrained space when the held vessel has liquid in it, free otherwise, timed
by Ruckig). While following, the joint states are checked against the trajectory every
tick; a tracking error stops the arm and fails the skill, and the Retry around it asks
for a new plan from where the arm is now to the same goal, under the same constraint.

:class:`MotionSkill` is the shared engine of the motion skills: a phase before the
motion, the motion, a phase after it (pick and place fill in the gripper phases).
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from chembt.bt.following import Follower, TrackingError, replan_trajectory, starts_here
from chembt.bt.skill import Param, Skill, SkillManifest


class MotionSkill(Skill):
    """Before-phase, trajectory, after-phase; each phase is ticked until it is done."""

    attempts = 3

    def initialise(self) -> None:
        self.phase = "before"
        self.follower: Follower | None = None
        self.feedback_message = ""
        self.progress = None

    # hooks ---------------------------------------------------------------------------
    def before_motion(self) -> Status:
        return Status.SUCCESS

    def after_motion(self) -> Status:
        return Status.SUCCESS

    # engine ----------------------------------------------------------------------------
    def update(self) -> Status:
        if self.phase == "before":
            status = self.before_motion()
            if status != Status.SUCCESS:
                return status
            self.phase = "move"
        if self.phase == "move":
            status = self._move()
            if status != Status.SUCCESS:
                return status
            self.phase = "after"
        return self.after_motion()

    def _move(self) -> Status:
        if self.trajectory is None:
            return Status.SUCCESS
        arm = self.backend.arm
        if self.follower is None:
            if not starts_here(arm, self.trajectory) and not self.replan("the arm is not at the start of the planned motion"):
                self.feedback_message = f"the arm is not at the start of the planned motion; {self.feedback_message}"
                return Status.FAILURE
            self.follower = Follower(arm, self.context.clock, self.trajectory)
            self.follower.start()
            self.event("motion_start", duration_s=self.trajectory.duration, samples=len(self.trajectory),
                       constrained=bool(self.trajectory.meta.get("constrained", False)))
        try:
            done = self.follower.poll()
        except TrackingError as exc:
            arm.stop()
            self.feedback_message = f"tracking lost: {exc}"
            self.event("motion_failed", reason=str(exc))
            return Status.FAILURE
        self.progress = self.follower.progress()
        if not done:
            self.feedback_message = f"moving {self.follower.elapsed():.1f} of {self.trajectory.duration:.1f} s"
            return Status.RUNNING
        self.event("motion_done", duration_s=self.follower.elapsed())
        self.feedback_message = f"moved in {self.follower.elapsed():.1f} s"
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.follower is not None and self.backend.arm.is_following():
            self.backend.arm.stop()  # interrupted (timeout, halt): do not leave the arm moving

    def replan_goal(self):
        """The configuration to reach when replanning (motion skills with moved goals override)."""
        return None

    def replan(self, reason: str = "") -> bool:
        if self.trajectory is None or self.backend is None:
            return False
        new, message = replan_trajectory(self.context, self.trajectory, goal=self.replan_goal())
        self.event("replan", reason=reason, ok=new is not None, message=message)
        if new is None:
            self.feedback_message = message
            return False
        self.trajectory = new
        self.follower = None
        return True


class ConstrainedMove(MotionSkill):
    manifest = SkillManifest(
        name="constrained_move",
        description="follow the planned motion, keeping a held vessel upright when it carries liquid",
        parameters={
            "vessel": Param("vessel", "the vessel held during the motion, if any", default=None),
            "constrained": Param("bool", "keep the held vessel upright", default=False),
            "tolerance": Param("angle", "largest tilt of the held vessel", default=0.1, minimum=0.0, maximum=np.pi / 2),
            "start": Param("text", "where the motion starts (symbolic, for the record)", default=None),
            "goal": Param("text", "where the motion ends (symbolic, for the record)", default=None),
        },
        requires=("arm", "planner"),
        pddl_action="move",
    )
