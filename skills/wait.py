"""wait: let time pass on the run clock (a simulated wait costs steps, not seconds)."""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt.skill import Param, PddlBinding, Skill, SkillManifest


class Wait(Skill):
    manifest = SkillManifest(
        name="wait",
        description="wait for a duration on the run clock",
        parameters={"duration_s": Param("time", "how long to wait", minimum=0.0, maximum=7 * 86400.0)},
        pddl_action="wait",
        pddl=PddlBinding(),
    )

    def update(self) -> Status:
        duration = self.args["duration_s"]
        elapsed = self.elapsed()
        self.progress = (min(elapsed, duration), duration, "s")
        if elapsed + 1e-9 >= duration:
            self.feedback_message = f"waited {duration:g} s"
            return Status.SUCCESS
        self.feedback_message = f"{duration - elapsed:.0f} s left"
        return Status.RUNNING
