"""weigh: read a stable value from the balance and keep it on the blackboard.

The solubility procedure weighs by difference on the precision balance (to 0.01 g, where
the hotplate's own scale resolves 1 g): the solid's beaker is set on the balance and
read before its pour and after it (the planner names the readings with
:func:`chembt.procedures.weighing.solid_weight_key`), and the water beaker stands on it
between pours, so what each lost is what went into the dish. This skill takes one such
reading (``/procedure/weights/<key>``); observe_turbidity takes the water's later ones itself.
"""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from chembt.bt.skill import Param, PddlBinding, Port, Skill, SkillManifest

READ_PERIOD_S = 0.2
WEIGHTS_PORT = Port("/procedure/weights", dict, "the balance's readings by name (g)")


class Weigh(Skill):
    manifest = SkillManifest(
        name="weigh",
        description="read a stable weight from a balance onto the blackboard",
        parameters={
            "device": Param("device", "the balance (default: the lab's balance)", default=None),
            "key": Param("text", "name of the weight on the blackboard", default="start"),
            "vessel": Param("vessel", "the vessel read on the balance (for the record)", default=None),
            "settle": Param("time", "longest wait for a stable reading", default=10.0, minimum=0.2),
        },
        requires=("balance",),
        inputs={"weights": WEIGHTS_PORT},
        outputs={"weights": WEIGHTS_PORT},
        pddl_action="weigh",
        pddl=PddlBinding(args={"device": "?s", "vessel": "?v"}),
    )

    def initialise(self) -> None:
        # the scale named, else the one under the vessel, else the lab's balance
        self.device = self.context.scale_under(
            self.args["vessel"], self.args["device"], required=False
        ) or self.context.device(None, "balance")
        self._read_at = self.now()
        self.feedback_message = f"weighing on {self.device.device_id}"

    def update(self) -> Status:
        outcome = read_stable(self, self.device, self.args["settle"])
        if outcome is None:
            return Status.RUNNING
        reading, why = outcome
        if reading is None:
            self.feedback_message = why
            return Status.FAILURE
        weights = dict(self.get("weights") or {})
        weights[self.args["key"]] = reading.value
        self.set("weights", weights)
        self.event(
            "weight",
            device=self.device.device_id,
            key=self.args["key"],
            vessel=self.args["vessel"],
            value=reading.value,
            unit=reading.unit,
        )
        self.feedback_message = f"{self.args['key']}: {reading.value:.2f} {reading.unit}"
        return Status.SUCCESS


def read_stable(skill: Any, device, settle_s: float, since: float | None = None):
    """Poll ``device`` until it reads stable: (reading, "") once it does, (None, why) after ``settle_s``, None meanwhile.

    ``skill`` is a Skill or a phase of one (``now``, ``elapsed``); its next reading time is kept on it as ``_read_at``."""
    now = skill.now()
    waited = skill.elapsed() if since is None else now - since
    if now < getattr(skill, "_read_at", now):
        return None
    skill._read_at = now + READ_PERIOD_S
    reading = device.read_weight()
    if reading.status == "ok" and reading.stable:
        return reading, ""
    if waited > settle_s:
        return None, (
            f"{device.device_id} did not settle within {settle_s:g} s "
            f"(last {reading.value:g} {reading.unit}, {reading.status})"
        )
    return None
