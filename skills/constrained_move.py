"""constrained_move: follow the plan's timed motion (upright when carrying liquid), replan when it fails.

Implements the PDDL action ``move``. The trajectory comes from the plan (OMPL on the
upright-constrained space when the held vessel has liquid in it, free otherwise, timed
by Ruckig). While following, the joint states are checked against the trajectory every
tick; a tracking error stops the arm and fails the skill, and the Retry around it asks
for a new plan from where the arm is now to the same goal, under the same constraint.
Given no planned motion (a hand-written tree), it plans one at run time to ``to`` with
the context's MotionPlanner.

:class:`MotionSkill` is the shared engine of the motion skills, a subtree of phases
(:class:`chembt.bt.phases.PhasedSkill`), each a status change of its own: the phases
before the motion, the motion, the phases after it, and an optional second motion (pick:
open, approach, grasp, lift; place: check the hand, descend, release, retreat). A retry
resumes where the last attempt got to: a pick that holds its vessel only redoes the
lift, it never lets go to start over.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from chembt.bt.following import Follower, TrackingError, replan_trajectory, starts_here
from chembt.bt.phases import Phase, PhasedSkill
from chembt.bt.skill import Param, PddlBinding, SkillManifest

PHASES = ("before", "move", "after", "move2", "done")


class MotionSkill(PhasedSkill):
    """before -> trajectory -> after -> second trajectory, each a phase (``key`` one of PHASES)."""

    attempts = 3
    second_trajectory_param: str | None = None  # the argument holding the second motion
    motion_names: tuple[str, str] = ("move", "second move")

    def __init__(self, name, args=None, context=None, trajectory=None, remap=None):
        super().__init__(name, args, context, trajectory, remap=remap)
        self.second = self.args.get(self.second_trajectory_param) if self.second_trajectory_param else None
        # a hand-written tree gives no motion: the skill plans its own when it runs
        self.plans_own_motion = self.trajectory is None and self.second is None
        self.reached = "before"  # the furthest phase finished, kept across attempts
        self._retrying = False

    def phases(self) -> list[Phase]:
        first, second = self.motion_names
        phases = [*self.before_phases(), FollowMotion(first, self, "trajectory", key="move"), *self.after_phases()]
        if self.second_trajectory_param:
            phases.append(FollowMotion(second, self, "second", key="move2"))
        return phases

    def before_phases(self) -> list[Phase]:
        """The phases before the motion (subclasses; their ``key`` is "before")."""
        return []

    def after_phases(self) -> list[Phase]:
        """The phases after the motion (subclasses; their ``key`` is "after")."""
        return []

    def initialise(self) -> None:
        super().initialise()
        start = self.resume_phase() if self._retrying else "before"
        self._retrying = False
        self.running_phase = next(
            (c for c in self.children if PHASES.index(getattr(c, "key", "before")) >= PHASES.index(start)),
            self.children[0],
        )
        self.feedback_message = ""
        self.progress = None

    def phase_succeeded(self, phase: Phase) -> None:
        self.reached = getattr(phase, "key", self.reached)

    @property
    def follower(self) -> Follower | None:
        """The motion being followed now (its trajectory is what the arm does: the 3-D view draws it), or None."""
        return getattr(self.running_phase, "follower", None)

    def resume_phase(self) -> str:
        """Where a retry starts (subclasses: after a grasp that holds, only the second motion)."""
        return "before"

    def plan_motion(self, attribute: str) -> tuple[object | None, str]:
        """Plan ``attribute``'s motion ("trajectory" or "second") at run time: (trajectory or None, message).

        Called when the skill was given no planned motion; subclasses say how (a move to
        ``to``, a grasp of the vessel where it is believed to stand, a placement)."""
        return None, f"{self.manifest.name} plans no motion of its own"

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
        return True


class FollowMotion(Phase):
    """Follow the skill's ``trajectory`` (or ``second``) on the arm, checked every tick; plan it first when
    the skill was given no motion. A tracking error stops the arm and fails the phase."""

    skill: MotionSkill

    def __init__(self, name: str, skill: MotionSkill, attribute: str, key: str):
        super().__init__(name, skill)
        self.attribute = attribute
        self.key = key

    def initialise(self) -> None:
        self.follower: Follower | None = None
        self.feedback_message = ""
        self.progress = None

    def update(self) -> Status:
        skill, attribute = self.skill, self.attribute
        trajectory = getattr(skill, attribute)
        if trajectory is None:
            if not skill.plans_own_motion:
                return Status.SUCCESS  # nothing planned for this part of the skill
            self.feedback_message = "planning the motion"
            trajectory, message = skill.plan_motion(attribute)
            skill.event("motion_planned", ok=trajectory is not None, message=message, which=attribute)
            if trajectory is None:
                self.feedback_message = message
                return Status.FAILURE
            setattr(skill, attribute, trajectory)
        arm = self.backend.arm
        if self.follower is None:
            if not starts_here(arm, trajectory):
                if not skill._replan(attribute, "the arm is not at the start of the planned motion"):
                    self.feedback_message = (
                        f"the arm is not at the start of the planned motion; {skill.feedback_message}"
                    )
                    return Status.FAILURE
                trajectory = getattr(skill, attribute)
            self.follower = Follower(arm, self.context.clock, trajectory)
            self.follower.start()
            self.event(
                "motion_start",
                duration_s=trajectory.duration,
                samples=len(trajectory),
                constrained=bool(trajectory.meta.get("constrained", False)),
                which=attribute,
            )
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
        if (
            new_status == Status.INVALID
            and getattr(self, "follower", None) is not None
            and self.backend.arm.is_following()
        ):
            self.backend.arm.stop()  # interrupted (timeout, halt): do not leave the arm moving


class ConstrainedMove(MotionSkill):
    manifest = SkillManifest(
        name="constrained_move",
        description="follow the planned motion, keeping a held vessel upright when it carries liquid",
        parameters={
            "from": Param("json", "the configuration the motion starts at (planner data)", default=None),
            "to": Param("json", "the configuration it ends at (planner data)", default=None),
            "constrained": Param("bool", "keep the held vessel upright", default=False),
            "holding": Param("json", "what the gripper holds during the motion, if anything", default=None),
            "tolerance_rad": Param(
                "angle", "largest tilt of the held vessel", default=0.1, minimum=0.0, maximum=np.pi / 2
            ),
        },
        requires=("arm", "planner"),
        pddl_action="move",
        pddl=PddlBinding(
            args={"from": "?q1", "to": "?q2", "constrained": "?t.constrained", "holding": "?t.holding"},
            trajectory="?t.trajectory",
        ),
    )

    def check(self) -> list[str]:
        if self.trajectory is None and self.args["to"] is None:
            return ["give to= (the joint configuration to reach) or a planned trajectory"]
        return []

    def plan_motion(self, attribute: str):
        """A motion from where the arm is to ``to`` (upright-constrained when ``constrained``)."""
        planner = self.context.planner
        if planner is None:
            return None, "no motion planner in this run"
        goal = np.asarray(self.args["to"], dtype=float).ravel()
        q_now = np.asarray(self.backend.arm.joint_state().positions, dtype=float)
        if goal.shape != q_now.shape:
            return None, f"to: a configuration of {q_now.size} joints, got {goal.size} values"
        result = planner.plan_to_config(
            q_now, goal, constrained=self.args["constrained"], tolerance=self.args["tolerance_rad"]
        )
        if not result.ok:
            return (
                None,
                f"no motion to the configuration ({getattr(result.reason, 'value', result.reason)}): {result.message}",
            )
        return result.trajectory, f"planned {result.trajectory.duration:.1f} s"
