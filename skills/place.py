"""place: carry the vessel down along the planned motion, open, check it was let go, retreat.

Fails before moving when the gripper holds nothing (a vessel dropped on the way is a
fault to report, not something to place).
"""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt.following import detach_held
from chembt.bt.belief import SCENE_PORT
from chembt.bt.skill import Param, PddlBinding, SkillManifest
from chembt.motion.trajectory import reversed_trajectory
from skills.constrained_move import MotionSkill
from skills.pick import GRASP_BINDING, GRASP_PARAMETERS, HOLDING_PORT, _pose_of, placed_pose


class Place(MotionSkill):
    second_trajectory_param = "retreat_trajectory"
    manifest = SkillManifest(
        name="place",
        description="set a held vessel down at the planned placement and release it",
        parameters=dict(
            vessel=Param("vessel", "the vessel being placed"),
            retreat_trajectory=Param("trajectory", "the retreat after letting go", default=None),
            **GRASP_PARAMETERS,
        ),
        requires=("arm", "gripper"),
        inputs={"scene": SCENE_PORT},
        outputs={"holding": HOLDING_PORT, "scene": SCENE_PORT},
        pddl_action="place",
        # down along the lift reversed, open, back along the approach reversed
        pddl=PddlBinding(args={**GRASP_BINDING, "retreat_trajectory": lambda bound: reversed_trajectory(bound["?t"].approach)},
                         trajectory=lambda bound: reversed_trajectory(bound["?t"].lift)),
    )

    def initialise(self) -> None:
        super().initialise()
        self._opening = False

    def resume_phase(self) -> str:
        """Let go already (the retreat failed): only the retreat is tried again."""
        if self.reached in ("after", "move2") and not self.backend.gripper.holding():
            return "move2"
        return "before"

    def before_motion(self) -> Status:
        if not self.backend.gripper.holding():
            self.feedback_message = f"not holding {self.args['vessel']}: nothing to place"
            self.event("place_refused", vessel=self.args["vessel"], reason="gripper holds nothing")
            return Status.FAILURE
        return Status.SUCCESS

    def after_motion(self) -> Status:
        gripper = self.backend.gripper
        if not self._opening:
            gripper.open()
            self._opening = True
            self.feedback_message = f"releasing {self.args['vessel']}"
            return Status.RUNNING
        if gripper.is_moving():
            return Status.RUNNING
        if gripper.holding():
            self.feedback_message = f"{self.args['vessel']} still held after opening"
            return Status.FAILURE
        self.set("holding", None)
        detach_held(self.context)
        self._believe_placed()
        self.event("released", vessel=self.args["vessel"])
        self.feedback_message = f"placed {self.args['vessel']}"
        return Status.SUCCESS

    def _believe_placed(self) -> None:
        """The vessel now stands where it was put: the next grasp and look at it start from there, not
        from where it was first seen (a beaker set on the balance and picked up again)."""
        vessel = self.args["vessel"]
        planned = _pose_of(self.args["pose"]) if self.args.get("pose") is not None else None
        belief = self.get("scene")
        pose = placed_pose(self.context, belief, vessel, self.backend.arm.joint_state().positions, planned)
        if pose is None or belief is None:
            return
        belief.believe(vessel, pose, self.now(), "placed")
        perception = getattr(getattr(self.context, "perception", None), "perception", None)
        if perception is not None and hasattr(perception, "moved"):
            perception.moved(vessel, pose)
