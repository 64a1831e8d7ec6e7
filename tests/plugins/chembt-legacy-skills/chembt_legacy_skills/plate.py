"""log_plate: read the hotplate's plate temperature a few times and report the mean.

Written the way README's "Write a skill plugin" told a lab to before ports existed: blackboard
keys as ``reads``/``writes`` tuples, ``self.read``/``self.write`` by key, its own ``__init__``
with the old signature, the device from ``context.device(...)``, a "number" parameter with
its unit in the doc. Do not modernise it: tests/test_bt_legacy_plugin.py checks that it still
runs, with deprecation warnings that say what to change.
"""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt.skill import Param, Skill, SkillManifest


class LogPlate(Skill):
    manifest = SkillManifest(
        name="log_plate",
        description="average the hotplate's plate temperature",
        parameters={
            "readings": Param("integer", "how many readings", default=3, minimum=1),
            "period": Param("number", "seconds between readings (s)", default=0.5, minimum=0.05),
        },
        requires=("hotplate",),
        reads=("/legacy/plate_log",),
        writes=("/legacy/plate_log", "/results/plate_c"),
    )

    def __init__(self, name, args=None, context=None, trajectory=None):
        super().__init__(name, args, context, trajectory)
        self.values = []

    def initialise(self) -> None:
        self.values = []
        self.next_at = self.now()
        self.hotplate = self.context.device(None, "hotplate")

    def update(self) -> Status:
        if self.now() < self.next_at:
            return Status.RUNNING
        self.next_at = self.now() + self.args["period"]
        self.values.append(self.hotplate.read_plate_temperature().value)
        self.progress = (len(self.values), self.args["readings"], "readings")
        self.feedback_message = f"{len(self.values)} of {self.args['readings']} readings"
        if len(self.values) < self.args["readings"]:
            return Status.RUNNING
        mean = sum(self.values) / len(self.values)
        log = list(self.read("/legacy/plate_log") or [])
        self.write("/legacy/plate_log", log + [mean])
        self.result("plate_c", round(mean, 2))
        return Status.SUCCESS
