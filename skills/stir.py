"""stir: run the hotplate's stirrer at a speed for a duration, and check that it turns.

A stirrer that does not reach half its setpoint within ``spin_up`` (a stir bar that
decoupled, a dead motor) fails the skill with the speed read back. With ``continuous``
(XDL StartStir) the stirrer is started and left on once it turns, and the next steps
happen while it stirs; with ``stop`` (StopStir) it is switched off; otherwise it stirs
for ``duration_s`` and stops.
"""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt.skill import Param, PddlBinding, Skill, SkillManifest

READ_PERIOD_S = 1.0


class Stir(Skill):
    manifest = SkillManifest(
        name="stir",
        description="stir at a speed for a duration on the hotplate-stirrer",
        parameters={
            "vessel": Param("vessel", "the vessel being stirred (for the record)", default=None),
            "device": Param("device", "the stirrer (default: the lab's hotplate)", default=None),
            "speed_rpm": Param("speed", "stirring speed", default=400.0, minimum=50.0, maximum=1700.0),
            "duration_s": Param("time", "how long to stir", default=0.0, minimum=0.0, maximum=86400.0),
            "continuous": Param("bool", "start the stirrer and leave it on", default=False),
            "stop": Param("bool", "switch the stirrer off", default=False),
            "spin_up": Param("time", "time allowed to reach half the speed", default=5.0, minimum=0.5),
        },
        requires=("hotplate",),
        pddl_action="stir",
        pddl=PddlBinding(args={"vessel": "?v", "device": "?s"}),
    )

    def initialise(self) -> None:
        self.device = self.context.stirrer_for(self.args["vessel"], self.args["device"])
        if self.args["stop"]:
            self.device.stop_stirrer()
            self.event("stir_stop", device=self.device.device_id)
            return
        self.device.set_stir_speed(self.args["speed_rpm"])
        self.device.start_stirrer()
        self.event("stir_start", device=self.device.device_id, speed_rpm=self.args["speed_rpm"])
        self._read_at = self.now()
        self._spinning = self.args["speed_rpm"] == 0
        self.feedback_message = f"stirring at {self.args['speed_rpm']:g} rpm"

    def update(self) -> Status:
        if self.args["stop"]:
            self.feedback_message = "stirrer off"
            return Status.SUCCESS
        now = self.now()
        if now >= self._read_at:
            self._read_at = now + READ_PERIOD_S
            speed = self.device.read_stir_speed().value
            if speed >= 0.5 * self.args["speed_rpm"]:
                self._spinning = True
            elif self._spinning and self.args["speed_rpm"] > 0 and speed < 0.2 * self.args["speed_rpm"]:
                self.device.stop_stirrer()
                self.feedback_message = (
                    f"stirrer stopped turning ({speed:g} rpm read, {self.args['speed_rpm']:g} rpm set)"
                )
                return Status.FAILURE
        if not self._spinning and self.elapsed() > self.args["spin_up"]:
            self.device.stop_stirrer()
            self.feedback_message = f"stirrer not turning: read back below half of {self.args['speed_rpm']:g} rpm after {self.args['spin_up']:g} s"
            return Status.FAILURE
        duration = self.args["duration_s"]
        if self.args["continuous"] or duration <= 0:
            return Status.SUCCESS if self._spinning else Status.RUNNING
        self.progress = (min(self.elapsed(), duration), duration, "s")
        if self.elapsed() + 1e-9 >= duration:
            self.device.stop_stirrer()
            self.feedback_message = f"stirred {duration:g} s at {self.args['speed_rpm']:g} rpm"
            return Status.SUCCESS
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and hasattr(self, "device") and not self.args["continuous"]:
            self.device.stop_stirrer()  # interrupted: don't leave it spinning
