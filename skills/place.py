"""place: carry the vessel down along the planned motion, open, check it was let go.

Fails before moving when the gripper holds nothing (a vessel dropped on the way is a
fault to report, not something to place).
"""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt.skill import Param, SkillManifest
from skills.constrained_move import MotionSkill


class Place(MotionSkill):
    manifest = SkillManifest(
        name="place",
        description="set a held vessel down at the planned placement and release it",
        parameters={
            "vessel": Param("vessel", "the vessel being placed"),
            "placement": Param("pose", "the vessel's pose when set down (bottom centre, world)", default=None),
            "support": Param("text", "what it is set on (table or a device id)", default=None),
        },
        requires=("arm", "gripper"),
        writes=("/holding",),
        pddl_action="place",
    )

    def initialise(self) -> None:
        super().initialise()
        self._opening = False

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
        self.write("/holding", None)
        self.event("released", vessel=self.args["vessel"])
        self.feedback_message = f"placed {self.args['vessel']}"
        return Status.SUCCESS
