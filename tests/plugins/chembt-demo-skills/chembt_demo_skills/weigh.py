"""weigh_sample: average a number of stable balance readings and report the mass."""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt import Param, Skill, SkillManifest, result_port


class WeighSample(Skill):
    manifest = SkillManifest(
        name="weigh_sample",
        description="average stable balance readings into a result",
        parameters={
            "readings": Param("integer", "how many stable readings to average", default=3, minimum=1, maximum=50),
            "key": Param("text", "the result's name", default="sample_g"),
            "period_s": Param("time", "time between readings", default=0.5, minimum=0.01),
        },
        requires=("balance",),
        outputs={"sample_g": result_port("sample_g", float, "the mean of the stable readings (g)")},
    )

    def initialise(self) -> None:
        self.values: list[float] = []
        self.next_at = self.now()

    def update(self) -> Status:
        if self.now() < self.next_at:
            return Status.RUNNING
        self.next_at = self.now() + self.args["period_s"]
        reading = self.backend.balance().read()
        if reading.stable:
            self.values.append(reading.value)
        self.progress = (len(self.values), self.args["readings"], "readings")
        if len(self.values) < self.args["readings"]:
            return Status.RUNNING
        mass = sum(self.values) / len(self.values)
        self.result("sample_g", round(mass, 3))
        self.feedback_message = f"{mass:.2f} g from {len(self.values)} readings"
        return Status.SUCCESS
