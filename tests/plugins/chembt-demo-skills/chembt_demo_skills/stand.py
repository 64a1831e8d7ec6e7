"""let_stand: a PDDL action and its skill from a plugin.

A Stir step of a vessel that stands on no stirrer cannot be planned with the built-in
domain (``stir`` needs a stirrer under the vessel). This plugin brings a second way to
mix it, letting it stand for the step's time (diffusion), as a PDDL action in its own
domain fragment (``let_stand.pddl``, merged into chembt's domain by the planner) and the
skill that runs it. The manifest's PddlBinding maps the action's arguments onto the
skill's parameters; the step's ``duration_s`` is handed over by the planner because the
action achieves the step's ``(stirred ?v)``.
"""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt import Param, PddlBinding, Skill, SkillManifest, result_port


class LetStand(Skill):
    manifest = SkillManifest(
        name="let_stand",
        description="mix a vessel that stands on no stirrer by letting it stand",
        parameters={
            "vessel": Param("vessel", "the vessel left to stand"),
            "duration_s": Param("time", "how long it stands", default=60.0, minimum=0.0, maximum=86400.0),
        },
        outputs={"stood_s": result_port("stood_s", float, "how long the vessel stood (s)")},
        pddl_action="let_stand",
        pddl=PddlBinding(args={"vessel": "?v"}, fragment="let_stand.pddl"),
    )

    def initialise(self) -> None:
        self.feedback_message = f"letting {self.args['vessel']} stand for {self.args['duration_s']:g} s"

    def update(self) -> Status:
        stood, total = self.elapsed(), self.args["duration_s"]
        self.progress = (min(stood, total), total, "s")
        if stood < total:
            return Status.RUNNING
        self.result("stood_s", round(stood, 2))
        self.feedback_message = f"{self.args['vessel']} stood {stood:.1f} s"
        return Status.SUCCESS
