"""stir: run the hotplate's stirrer at a speed for a duration, and check that it turns.

A stirrer that does not reach half its setpoint within ``spin_up`` (a stir bar that
decoupled, a dead motor) fails the skill with the speed read back. With ``duration`` 0
the stirrer is started and left on (the next steps happen while it stirs); otherwise it
is stopped at the end unless ``keep_on``.
"""

from __future__ import annotations

from py_trees.common import Status

from chembt.bt.skill import Param, Skill, SkillManifest

READ_PERIOD_S = 1.0


class Stir(Skill):
    manifest = SkillManifest(
        name="stir",
        description="stir at a speed for a duration on the hotplate-stirrer",
        parameters={
            "vessel": Param("vessel", "the vessel being stirred (for the record)", default=None),
            "device": Param("device", "the stirrer (default: the lab's hotplate)", default=None),
            "speed": Param("speed", "stirring speed", default=400.0, minimum=0.0, maximum=1700.0),
            "duration": Param("time", "how long to stir (0: start and leave on)", default=0.0, minimum=0.0, maximum=86400.0),
            "keep_on": Param("bool", "leave the stirrer on at the end", default=False),
            "spin_up": Param("time", "time allowed to reach half the speed", default=5.0, minimum=0.5),
        },
        requires=("hotplate",),
        pddl_action="stir",
    )

    def initialise(self) -> None:
        self.device = self.context.device(self.args["device"], "hotplate")
        self.device.set_stir_speed(self.args["speed"])
        self.device.start_stirrer()
        self.event("stir_start", device=self.device.device_id, speed_rpm=self.args["speed"])
        self._read_at = self.now()
        self._spinning = self.args["speed"] == 0
        self.feedback_message = f"stirring at {self.args['speed']:g} rpm"

    def update(self) -> Status:
        now = self.now()
        if now >= self._read_at:
            self._read_at = now + READ_PERIOD_S
            speed = self.device.read_stir_speed().value
            if speed >= 0.5 * self.args["speed"]:
                self._spinning = True
            elif self._spinning and self.args["speed"] > 0 and speed < 0.2 * self.args["speed"]:
                self.device.stop_stirrer()
                self.feedback_message = f"stirrer stopped turning ({speed:g} rpm read, {self.args['speed']:g} rpm set)"
                return Status.FAILURE
        if not self._spinning and self.elapsed() > self.args["spin_up"]:
            self.device.stop_stirrer()
            self.feedback_message = f"stirrer not turning: read back below half of {self.args['speed']:g} rpm after {self.args['spin_up']:g} s"
            return Status.FAILURE
        duration = self.args["duration"]
        if duration <= 0:
            return Status.SUCCESS if self._spinning else Status.RUNNING
        self.progress = (min(self.elapsed(), duration), duration, "s")
        if self.elapsed() + 1e-9 >= duration:
            if not self.args["keep_on"]:
                self.device.stop_stirrer()
            self.feedback_message = f"stirred {duration:g} s at {self.args['speed']:g} rpm"
            return Status.SUCCESS
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and hasattr(self, "device") and not self.args["keep_on"]:
            self.device.stop_stirrer()  # interrupted: don't leave it spinning
