"""tare: zero a scale (the balance, or the hotplate's built-in scale) and wait until it reads zero.

A scale that does not settle at zero within ``settle`` fails the skill with its last
reading (something still moving on the pan, a draught, a broken load cell).

When it zeroed each scale goes on the blackboard (``/scales/zeroed``: device id -> time s): a measurement
that reads one scale across many steps (the solubility search's dish, :class:`chembt.procedures.DishLoss`)
must know where its zero changed.
"""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt.skill import Param, PddlBinding, Port, Skill, SkillManifest

READ_PERIOD_S = 0.5
ZEROED_PORT = Port("/scales/zeroed", dict, "device id -> when that scale was last tared (s, the run's clock)")


class Tare(Skill):
    manifest = SkillManifest(
        name="tare",
        description="tare a scale and wait for a stable zero",
        parameters={
            "device": Param("device", "the scale (default: the balance, else the hotplate's scale)", default=None),
            "vessel": Param("vessel", "the vessel standing on the scale (for the record)", default=None),
            "settle": Param("time", "longest wait for a stable zero", default=15.0, minimum=0.5),
            "resolution": Param("mass", "how close to zero counts as zero", default=None, minimum=0.0),
        },
        inputs={"zeroed": ZEROED_PORT},
        outputs={"zeroed": ZEROED_PORT},
        pddl_action="tare",
        pddl=PddlBinding(args={"device": "?s", "vessel": "?d"}),
    )

    def initialise(self) -> None:
        # the scale named, else the one under the vessel, else the balance, else the hotplate's scale
        self.device = (
            self.context.scale_under(self.args["vessel"], self.args["device"], required=False)
            or self.context.capability("balance")
            or self.context.device(None, "scale")
        )
        self.resolution = self.args["resolution"]
        if self.resolution is None:
            self.resolution = self.device.resolution_g + 0.01  # one display step from zero (0.02 g, 1 g)
        self.device.tare()
        self.set("zeroed", dict(self.get("zeroed") or {}) | {self.device.device_id: self.now()})
        self.event("tare", device=self.device.device_id, vessel=self.args["vessel"])
        self._read_at = self.now() + READ_PERIOD_S
        self.feedback_message = f"taring {self.device.device_id}"

    def update(self) -> Status:
        now = self.now()
        if now < self._read_at:
            return Status.RUNNING
        self._read_at = now + READ_PERIOD_S
        reading = self.device.read_weight()
        if reading.stable and reading.status == "ok" and abs(reading.value) <= self.resolution:
            self.feedback_message = f"{self.device.device_id} reads {reading.value:g} {reading.unit}"
            return Status.SUCCESS
        if self.elapsed() > self.args["settle"]:
            self.feedback_message = (
                f"{self.device.device_id} did not settle at zero within {self.args['settle']:g} s "
                f"(last reading {reading.value:g} {reading.unit}, {'stable' if reading.stable else 'unstable'}, {reading.status})"
            )
            return Status.FAILURE
        return Status.RUNNING
