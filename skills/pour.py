"""pour: tilt the held vessel with the wrist until the scale under the target says enough.

The arm is already at the pour configuration (the planner's ``q``: the held vessel upright,
its lip over the target). The skill turns the last joint (panda8's servo, panda7's joint 7)
at the angular velocity a pouring controller asks for (:mod:`chembt.control`: the paper's
shaping-function controller by default, or the PD baseline), fed by the scale under the
target (the IKA's built-in scale, or the balance) and the vessel's tilt measured from the
joint states. It never reads anything a real robot could not: readings and joint states.
At the end the arm is back where it started, so the next planned motion starts there.

A powder is poured shaken (the granular controller asks for it): the hand oscillates
vertically by ``shake_amplitude_m`` at ``shake_hz`` (1.5 mm at 8 Hz is 0.39 g) through the
joints other than the wrist, with the hand's orientation held, in whole cycles.

The source's fill (what the controller's lip model needs) comes from the lab layout and
is kept up to date on the blackboard (``/fill``: vessel id -> mL or g) as pours take from it. With
``increment_from`` the mass to pour is read from that blackboard key when it is set (the
solubility procedure's next water increment).
"""

from __future__ import annotations

import math

import numpy as np
import py_trees
from py_trees.common import Status

from chembt.bt.skill import Param, PddlBinding, Port, Skill, SkillManifest, result_port
from chembt.capabilities import Reading
from chembt.chemistry import substance
from chembt.control import CONTROLLERS, ScaleProfile, ShapingParams, TiltVolumeModel, make_controller
from chembt.control.pouring import PourCommand
from chembt.errors import ChembtError, DeviceError, InputError

READ_PERIOD_S = 0.1  # how often the scale is polled (a NAMUR device answers about 10 times a second)
SETTLE_RAD = 0.002  # the wrist is back when within this of where it started
RETURN_GAIN = 4.0  # 1/s, the last few milliradians back to the start angle
SPOUT_ALLOWANCE_M = 0.002  # a lab beaker's spout dips a millimetre or few below its rim (the controller fits the rest)
LIMIT_MARGIN_RAD = 0.01  # the wrist stops this short of its joint limit
FOLLOW_GAIN = 8.0  # 1/s: the hand closes on where a powder's offsets want it ...
FOLLOW_MAX_M_S = 0.15  # ... at most this fast
FOLLOW_BACK_M = 0.002  # back at the pour pose within this, the joints return to where the pour started
FOLLOW_WAIT_M = 0.004  # the wrist tilts further only while the hand is this close to where its offsets want it
LIMIT_HOLD_S = 40.0  # held at the limit this long without reaching the target: the source cannot pour more
SHORT_FAIL_FRACTION = 0.5  # a pour that stops below this share of its target failed (the step did not happen);
# above it the step goes on with what was weighed (the solubility uses the measured mass). A procedure's increment
# never fails short: the next look weighs what it poured (by difference), and asks again if it was nothing
DEFAULTS = ShapingParams()
FILL_PORT = Port("/fill", dict, "vessel id -> what it holds now (mL of a liquid, g of a solid), as pours take from it")
NEXT_INCREMENT_PORT = Port(
    "/procedure/next_increment", dict, "the solubility procedure's next dose: vessel, reagent, g"
)
POURS_TOTAL_PORT = Port("/pours/total", dict, "(target, reagent) -> g poured so far")
SCALE_DELAYS_PORT = Port("/scales/delay_s", dict, "scale device id -> its delay (s) as the last pour onto it measured")


class Pour(Skill):
    manifest = SkillManifest(
        name="pour",
        description="pour from the held vessel into a target until the scale under it reads the target mass",
        parameters={
            "vessel": Param("vessel", "the held vessel poured from"),
            "target": Param("vessel", "the vessel poured into"),
            "reagent": Param("text", "what is poured (default: the source's contents)", default=None),
            "target_g": Param("mass", "the mass to pour", default=None, minimum=0.0, maximum=2000.0),
            "target_ml": Param(
                "volume",
                "the volume to pour (converted with the reagent's density)",
                default=None,
                minimum=0.0,
                maximum=2000.0,
            ),
            "increment_from": Param(
                "text",
                "blackboard key that, when set, holds the mass (g) to pour instead "
                "(default: the solubility procedure's next increment, when it is for this target and reagent)",
                default=None,
            ),
            "scale": Param(
                "device", "the scale under the target (default: the device the target stands on)", default=None
            ),
            "controller": Param("text", "pouring controller", default="shaping", choices=CONTROLLERS),
            "pour_direction": Param(
                "integer",
                "sign of the wrist velocity that tilts the lip down (planner data)",
                default=1,
                minimum=-1,
                maximum=1,
            ),
            "q": Param("json", "the pour configuration (planner data)", default=None),
            "offsets": Param(
                "json",
                "a powder's pour: (tilt rad, dx, dy, dz m) the hand follows from the pour pose so that the stream "
                "falls a short way onto the target (planner data: chembt.tamp.samplers.pour.PourSampler.landing_offsets)",
                default=None,
            ),
            "grasp": Param("json", "the side grasp (planner data)", default=None),
            "kp": Param(
                "fraction",
                "shaping: fraction of the predicted error a burst pours",
                default=DEFAULTS.kp,
                minimum=0.05,
                maximum=1.0,
            ),
            "kd": Param(
                "time", "shaping: damping on the reading's rate", default=DEFAULTS.kd, minimum=0.0, maximum=5.0
            ),
            "tolerance_g": Param(
                "mass",
                "done when the settled reading is this close below the target",
                default=DEFAULTS.tolerance_g,
                minimum=0.0,
            ),
            "max_rate": Param(
                "angular_velocity", "wrist speed limit", default=DEFAULTS.max_rate, minimum=0.05, maximum=2.6
            ),
            "pd_kp": Param(
                "angular_velocity_per_mass", "PD baseline: wrist speed per g of error", default=0.004, minimum=0.0
            ),
            "time_limit_s": Param("time", "give up (upright again) after this long", default=150.0, minimum=1.0),
            "shake_amplitude_m": Param(
                "length",
                "vertical amplitude of the hand's shaking while a powder is poured",
                default=0.0015,
                minimum=0.0,
                maximum=0.005,
            ),
            "shake_hz": Param("frequency", "frequency of the shaking", default=8.0, minimum=1.0, maximum=15.0),
        },
        requires=("arm",),
        inputs={
            "fill": FILL_PORT,
            "next_increment": NEXT_INCREMENT_PORT,
            "pours_total": POURS_TOTAL_PORT,
            "scale_delays": SCALE_DELAYS_PORT,
        },
        outputs={
            "fill": FILL_PORT,
            "scale_delays": SCALE_DELAYS_PORT,
            "pours_last": Port("/pours/last", dict, "this pour: vessel, target, reagent, target_g, reading_g, ..."),
            "pours_total": POURS_TOTAL_PORT,
            "poured_g": result_port("poured_g", float),
        },
        pddl_action="pour",
        pddl=PddlBinding(
            args={
                "vessel": "?v",
                "target": "?d",
                "reagent": "?r",
                "scale": "?s",
                "q": "?q",
                "pour_direction": lambda bound: getattr(bound["?q"], "pour_direction", 1),
                "offsets": lambda bound: getattr(bound["?q"], "offsets", None),
                "grasp": "?g",
            }
        ),
    )

    def __init__(self, name, args=None, context=None, trajectory=None, remap=None):
        super().__init__(name, args, context, trajectory, remap=remap)
        key = self.args["increment_from"]
        if key:
            self.increment_key = key if key.startswith("/") else f"/procedure/{key}"
            self._bb.register_key(key=self.increment_key, access=py_trees.common.Access.READ)
        else:
            self.increment_key = None

    # -- set-up -----------------------------------------------------------------------
    def check(self) -> list[str]:
        """A user's mistakes, found against the layout before the run (InputError, exit 2): what to pour, from
        what, onto which scale, and whether it fits."""
        lab = self.context.lab
        if lab is None:
            return []
        args, problems = self.args, []
        source, target = lab.vessels[args["vessel"]], lab.vessels[args["target"]]
        if source.id == target.id:
            problems.append(f"pours {source.id} into itself")
        if args["target_g"] is None and args["target_ml"] is None and not args["increment_from"]:
            problems.append("give target_g or target_ml (or increment_from, a blackboard key holding the mass)")
        try:
            reagent = substance(args["reagent"] or _main_content(source))
        except ChembtError as exc:
            return problems + [str(exc)]
        mass = (
            args["target_g"] if args["target_g"] is not None else (args["target_ml"] or 0.0) * reagent.density_g_per_ml
        )
        earlier = self._earlier_pours()
        held = _layout_mass_g(source, reagent)
        if held is not None:
            held -= sum(float(a.get("target_g") or 0.0) for a in earlier if a.get("vessel") == source.id)
            if mass > held + 1e-9:
                problems.append(
                    f"asks for {mass:g} g of {reagent.name} but {source.id} holds {max(held, 0.0):g} g "
                    "(the layout's, less what the plan poured from it before)"
                )
        density = (
            reagent.density_g_per_ml
            if reagent.phase == "liquid"
            else (reagent.bulk_density_g_per_ml or reagent.density_g_per_ml)
        )
        holding_ml = target.contents.liquid_ml + sum(
            _liquid_ml(a, lab) for a in earlier if a.get("target") == target.id
        )
        if holding_ml + mass / density > target.capacity_ml + 1e-9:
            problems.append(
                f"{mass:g} g of {reagent.name} ({mass / density:.1f} mL) into {target.id} "
                f"(holding {holding_ml:.1f} mL) is beyond its capacity of {target.capacity_ml:g} mL"
            )
        moved = any(a.name == "place" and a.args.get("vessel") == target.id for a in self.plan_before)
        scale = args["scale"] or target.support
        scales = [d.id for d in lab.devices.values() if _is_scale(d)]
        if (args["scale"] or not moved) and (scale not in lab.devices or not _is_scale(lab.devices[scale])):
            where = f"the scale {scale!r} given" if args["scale"] else f"{target.id} stands on {scale}, which"
            problems.append(
                f"{where} is not a scale, so nothing can weigh what is poured (scales: {', '.join(scales) or 'none'})"
            )
        return problems

    def setup(self, problems: list | None = None, **kwargs) -> None:
        """Before the first tick: the checks, and the context a pour cannot run without."""
        super().setup(problems, **kwargs)
        if self.context.lab is None or self.context.robot is None:
            raise DeviceError("pour: needs the lab layout and the robot model (kinematics) in the skill context")

    def _earlier_pours(self) -> list[dict]:
        """The plan's pours before this one (a loop's once), their arguments validated (unit strings read);
        one with bad arguments is reported at its own node, not counted here."""
        out = []
        for action in self.plan_before:
            if action.name == "pour":
                try:
                    out.append(self.manifest.validate(action.args, lab=self.context.lab))
                except InputError:
                    continue
        return out

    def initialise(self) -> None:
        lab = self.context.lab
        self.source = lab.vessels[self.args["vessel"]]
        self.target_vessel = lab.vessels[self.args["target"]]
        self.reagent = substance(self.args["reagent"] or _main_content(self.source))
        self.mass_g = self._mass_to_pour()
        self.scale_device = self.context.scale_under(self.target_vessel.id, self.args["scale"])
        profile = ScaleProfile.for_device(self.scale_device.profile, self._calibration())
        kind = self.args["controller"]
        arm = self.backend.arm
        state = arm.joint_state()
        self.wrist = len(state.positions) - 1
        self.q0 = np.array(state.positions, dtype=float)
        self.direction = 1.0 if self.args["pour_direction"] >= 0 else -1.0
        # the vessel is upright now: its axis, in the hand's frame, is the world's vertical
        T0 = self.context.robot.fk(self.q0, "tcp")
        R = T0[:3, :3]
        self.axis_in_tcp = R.T @ np.array([0.0, 0.0, 1.0])
        self.p0 = T0[:3, 3].copy()  # the hand at the pour pose (the robot's base frame)
        rows = self.args["offsets"]
        self.offsets = np.array(rows, dtype=float).reshape(-1, 4) if rows else None
        max_tilt = min(DEFAULTS.max_tilt, self._tilt_limit())
        if kind == "shaping":
            self.controller = make_controller(
                "shaping",
                self.mass_g,
                profile,
                self._lip_model(),
                law=self._law(),
                kp=self.args["kp"],
                kd=self.args["kd"],
                tolerance_g=self.args["tolerance_g"],
                max_rate=self.args["max_rate"],
                max_tilt=max_tilt,
            )
        else:
            self.controller = make_controller(
                "pd",
                self.mass_g,
                profile,
                self._lip_model(),
                kp=self.args["pd_kp"],
                max_rate=self.args["max_rate"],
                max_tilt=max_tilt,
            )
        self.tilt0 = 0.0
        self._reading: Reading | None = None
        self._read_at = -math.inf
        self._command: PourCommand | None = None
        self._returning_home = False
        self._at_limit_since: float | None = None  # run time since which the wrist has been held at its limit
        self._shake_since: float | None = None  # run time at which the current shaking began
        self._timed_out = False  # per run: a loop round or a retry starts this node again
        self.feedback_message = (
            f"pouring {self.mass_g:.2f} g of {self.reagent.name} into {self.target_vessel.id} ({kind})"
        )
        self.event(
            "pour_start",
            vessel=self.source.id,
            target=self.target_vessel.id,
            reagent=self.reagent.name,
            target_g=self.mass_g,
            controller=kind,
            scale=self.scale_device.device_id,
        )

    def _calibration(self) -> dict | None:
        """The scale's calibration stored in the layout for this bench (``calibration: {delay: 2.7 s}``), else the
        delay an earlier pour of this run measured on it: a pour that must find the delay first probes dry and
        waits out the longest delay believed possible after each probe, which on the IKA doubles a small dose's
        time (a solubility search pours 20-30 of them onto the same scale)."""
        spec = self.context.lab.devices.get(self.scale_device.device_id)
        calibration = getattr(spec, "calibration", None) or None
        if calibration is None or calibration.get("delay_s") is None:
            measured = (self.get("scale_delays") or {}).get(self.scale_device.device_id)
            if measured is not None:
                return {**(calibration or {}), "delay_s": float(measured)}
        return calibration

    def _tilt_limit(self) -> float:
        """The tilt the vessel reaches with the wrist at its limit in the pouring direction (the controller's
        limit: beyond it the wrist cannot go, so a nearly empty stock is tapped there instead)."""
        robot = self.context.robot
        q = self.q0.copy()
        limit = robot.lower[self.wrist] if self.direction < 0 else robot.upper[self.wrist]
        q[self.wrist] = limit - self.direction * 2.0 * LIMIT_MARGIN_RAD
        return self.tilt(q)

    def _mass_to_pour(self) -> float:
        """The target: a procedure's increment (then ``self.increment`` is True) or the step's own mass."""
        self.increment = False
        key = self.increment_key
        if key:
            value = self.read(key)
            if value is not None:
                self.increment = True
                return float(value)
        planned = self.get("next_increment")
        if (
            planned
            and planned.get("vessel") == self.target_vessel.id
            and planned.get("reagent")
            and substance(planned["reagent"]).name == self.reagent.name
        ):
            self.increment = True
            return float(planned["g"])
        if self.args["target_g"] is not None:
            return float(self.args["target_g"])
        if self.args["target_ml"] is not None:
            return float(self.args["target_ml"]) * self.reagent.density_g_per_ml
        raise DeviceError(f"pour {self.name}: give target_g or target_ml (or set {key!r} on the blackboard)")

    def _law(self) -> str:
        return "liquid" if self.reagent.phase == "liquid" else "granular"

    def _lip_model(self) -> TiltVolumeModel:
        """The source's inside as the controller's lip model, with what it holds now."""
        v = self.source
        fill = (self.get("fill") or {}).get(v.id)
        if fill is None:
            contents = v.contents
            fill = contents.liquid_ml if self.reagent.phase == "liquid" else contents.solid_g
        radius = max(v.radius_m - v.wall_m, 0.5 * v.radius_m)
        height = v.height_m - min(v.wall_m, 0.3 * v.height_m) - SPOUT_ALLOWANCE_M
        if self.reagent.phase == "liquid":
            return TiltVolumeModel(radius, height, fill, 0.0, self.reagent.density_g_per_ml)
        bulk = self.reagent.bulk_density_g_per_ml or self.reagent.density_g_per_ml
        repose = math.radians((self.reagent.angle_of_repose_deg or 35.0) - 3.0)  # the avalanche settles lower
        return TiltVolumeModel(radius, height, fill / bulk, repose, bulk)

    # -- measuring -----------------------------------------------------------------------
    def tilt(self, q) -> float:
        axis = self.context.robot.fk(q, "tcp")[:3, :3] @ self.axis_in_tcp
        return float(math.acos(max(-1.0, min(1.0, axis[2]))))

    def _tilt_gain(self, q) -> float:
        """d(tilt)/d(wrist angle) in the pouring direction (1 for a horizontal wrist axis)."""
        step = 1e-3
        q2 = q.copy()
        q2[self.wrist] += self.direction * step
        gain = (self.tilt(q2) - self.tilt(q)) / step
        return gain if gain > 0.2 else 1.0

    def _poll(self) -> None:
        now = self.now()
        if now < self._read_at:
            return
        self._read_at = now + READ_PERIOD_S
        reading = self.scale_device.read_weight()
        if reading.status not in ("ok",):
            raise DeviceError(
                f"pour: {self.scale_device.device_id} reports {reading.status} ({reading.value:g} {reading.unit})"
            )
        self._reading = reading

    # -- ticking ------------------------------------------------------------------------------
    def update(self) -> Status:
        arm = self.backend.arm
        gripper = getattr(self.backend, "gripper", None)
        if gripper is not None and not gripper.holding():
            arm.set_joint_velocities(np.zeros(len(self.q0)))
            self.feedback_message = f"pour: not holding {self.source.id}"
            return Status.FAILURE
        q = np.array(arm.joint_state().positions, dtype=float)
        if self._returning_home:
            return self._settle(q)
        self._poll()
        tilt = self.tilt(q)
        reading = self._reading
        cmd = self.controller.update(
            self.now(), None if reading is None else reading.value, None if reading is None else reading.stamp, tilt
        )
        self._command = cmd
        self.progress = (max(cmd.reading_g, 0.0), self.mass_g, "g")
        if cmd.done or self.elapsed() > self.args["time_limit_s"]:
            if not cmd.done:
                self.feedback_message = f"pour: gave up after {self.args['time_limit_s']:g} s at {cmd.reading_g:.2f} g"
                self._timed_out = True
            self._returning_home = True
            return self._settle(q)
        follow = self._follow(q, tilt)
        velocity = self._shake_velocity(q, cmd.shake, tap=cmd.phase == "tap", follow=follow)
        velocity[self.wrist] = self.direction * cmd.tilt_rate / self._tilt_gain(q)
        if follow is not None and cmd.tilt_rate > 0 and np.linalg.norm(follow) > FOLLOW_GAIN * FOLLOW_WAIT_M:
            velocity[self.wrist] = 0.0  # the wrist tilts on once the hand is where its offsets want it
        robot = self.context.robot
        if (
            velocity[self.wrist] < 0
            and q[self.wrist] <= robot.lower[self.wrist] + LIMIT_MARGIN_RAD
            or velocity[self.wrist] > 0
            and q[self.wrist] >= robot.upper[self.wrist] - LIMIT_MARGIN_RAD
        ):
            # the wrist goes no further: hold it there (the controller, told this limit, taps a powder there)
            velocity[self.wrist] = 0.0
            self._at_limit_since = self.now() if self._at_limit_since is None else self._at_limit_since
            if cmd.reading_g >= self.mass_g - self.args["tolerance_g"]:
                self.feedback_message = f"pour: {cmd.reading_g:.2f} of {self.mass_g:.2f} g read at the wrist's limit"
                self._returning_home = True  # the target is reached: done
                return self._settle(q)
            if self.now() - self._at_limit_since > LIMIT_HOLD_S:
                self.feedback_message = (
                    f"pour: the wrist ({self.context.robot.joint_names[self.wrist]}) is at its limit "
                    f"at {tilt:.2f} rad of tilt with {cmd.reading_g:.2f} of {self.mass_g:.2f} g read "
                    f"after {LIMIT_HOLD_S:g} s there: {self.source.id} cannot pour more"
                )
                self._timed_out = True
                self._returning_home = True
                return self._settle(q)
        else:
            self._at_limit_since = None
        arm.set_joint_velocities(velocity)
        self.feedback_message = (
            f"{cmd.phase}: {cmd.reading_g:.2f} of {self.mass_g:.2f} g read, {cmd.predicted_g:.2f} g predicted"
        )
        return Status.RUNNING

    def _follow(self, q, tilt: float | None) -> np.ndarray | None:
        """The hand's velocity (the robot's base frame) towards where the offsets want it at ``tilt`` (None: back to the
        pour pose), or None when this pour has no offsets."""
        if self.offsets is None:
            return None
        rows = self.offsets
        want = np.zeros(3)
        if tilt is not None and tilt >= rows[0, 0]:
            want = np.array([np.interp(tilt, rows[:, 0], rows[:, k]) for k in (1, 2, 3)])
        error = self.p0 + want - self.context.robot.fk(q, "tcp")[:3, 3]
        velocity = FOLLOW_GAIN * error
        speed = float(np.linalg.norm(velocity))
        return velocity * (FOLLOW_MAX_M_S / speed) if speed > FOLLOW_MAX_M_S else velocity

    def _shake_velocity(self, q, shake: bool, tap: bool = False, follow: np.ndarray | None = None) -> np.ndarray:
        """Joint velocities of the hand's vertical shaking (zeros when not shaking), plus its ``follow`` velocity
        (m/s, the robot's base frame: a powder's pour following its offsets).

        v_z = A w sin(w tau) from tau = 0: the hand rises A (1 - cos) and is back at every
        whole cycle, where a shaking the controller no longer asks for ends. A tap (at the
        tilt limit) shakes along the pouring direction as well: the powder is rocked towards the lip.
        """
        velocity = np.zeros(len(q))
        amplitude, hz = self.args["shake_amplitude_m"], self.args["shake_hz"]
        now = self.now()
        linear = np.zeros(3) if follow is None else np.asarray(follow, dtype=float)
        if self._shake_since is None and (not shake or amplitude <= 0.0):
            return self._hand_velocity(q, linear, velocity) if follow is not None else velocity
        if self._shake_since is None:
            self._shake_since = now
        tau = now - self._shake_since
        if not shake and math.floor(tau * hz) > math.floor((tau - self._tick_period()) * hz):
            self._shake_since = None  # a whole cycle is complete: stop here
            return self._hand_velocity(q, linear, velocity) if follow is not None else velocity
        omega = 2.0 * math.pi * hz
        along = np.array([0.0, 0.0, 1.0])
        if tap:
            axis = self.context.robot.fk(q, "tcp")[:3, :3] @ self.axis_in_tcp
            horizontal = np.array([axis[0], axis[1], 0.0])
            norm = float(np.linalg.norm(horizontal))
            if norm > 1e-6:
                along = (along + horizontal / norm) / math.sqrt(2.0)
        return self._hand_velocity(q, linear + along * (amplitude * omega * math.sin(omega * tau)), velocity)

    def _hand_velocity(self, q, linear: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """``velocity`` with the joints other than the wrist moving the hand at ``linear`` (m/s), not turning it."""
        twist = np.r_[linear, 0.0, 0.0, 0.0]
        others = [j for j in range(len(q)) if j != self.wrist]
        J = self.context.robot.jacobian(q, "tcp")[:, others]
        velocity[others] = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), twist)
        return velocity

    def _tick_period(self) -> float:
        """The executive's control period (the time between two ticks of this skill)."""
        return float(getattr(self.backend, "control_period", 0.01))

    def _settle(self, q) -> Status:
        """Bring the arm back to its start configuration exactly (the shaking's leftovers too), then report. A hand
        that followed offsets goes back to the pour pose first, still tilted (lowered over the target, the vessel's
        bottom edge would dip onto the rim as it turned upright)."""
        arm = self.backend.arm
        follow = self._follow(q, None)
        if follow is not None and np.linalg.norm(follow) > FOLLOW_GAIN * FOLLOW_BACK_M:
            arm.set_joint_velocities(self._hand_velocity(q, follow, np.zeros(len(q))))
            return Status.RUNNING
        error = self.q0 - q
        if np.abs(error).max() > SETTLE_RAD:
            rate = np.clip(np.abs(error) * RETURN_GAIN, 0.02, self.args["max_rate"])
            velocity = np.where(np.abs(error) > SETTLE_RAD, np.copysign(rate, error), 0.0)
            arm.set_joint_velocities(velocity)
            return Status.RUNNING
        arm.set_joint_velocities(np.zeros(len(q)))
        return self._finish()

    def _finish(self) -> Status:
        cmd = self._command
        poured = cmd.reading_g if cmd is not None else 0.0
        delay = getattr(self.controller, "delay", None)  # what it knew of the scale's delay (a ScaleDelay)
        fills = dict(self.get("fill") or {})
        fill = fills.get(self.source.id)
        if fill is None:
            fill = self.source.contents.liquid_ml if self.reagent.phase == "liquid" else self.source.contents.solid_g
        taken = poured / self.reagent.density_g_per_ml if self.reagent.phase == "liquid" else poured
        fills[self.source.id] = max(fill - taken, 0.0)
        self.set("fill", fills)
        record = {
            "vessel": self.source.id,
            "target": self.target_vessel.id,
            "reagent": self.reagent.name,
            "target_g": self.mass_g,
            "reading_g": poured,
            "time_s": self.elapsed(),
            "done_s": self.now(),  # when the target got it (a scale read across steps dates its contents by it)
            "scale": self.scale_device.device_id,
            "controller": self.args["controller"],
            "delay_s": None if delay is None else round(delay.value, 3),  # the scale's delay as this pour knew it
            "delay_measured": bool(delay is not None and delay.estimates),
        }
        self.set("pours_last", record)
        totals = dict(self.get("pours_total") or {})
        totals[(self.target_vessel.id, self.reagent.name)] = (
            totals.get((self.target_vessel.id, self.reagent.name), 0.0) + poured
        )
        self.set("pours_total", totals)
        if delay is not None and delay.estimates:  # measured from this pour's readings (not a prior or a bound)
            delays = self.get("scale_delays") or {}
            self.set("scale_delays", {**delays, self.scale_device.device_id: delay.value})
        self.result("poured_g", round(poured, 3))
        self.event("pour_done", **record)
        if self._timed_out:
            return Status.FAILURE
        short = poured < self.mass_g - self.args["tolerance_g"]  # the controller ran out of bursts or time
        if short and poured < SHORT_FAIL_FRACTION * self.mass_g and not self.increment:
            self.feedback_message = (
                f"pour: the controller stopped at {poured:.2f} of {self.mass_g:.2f} g read "
                f"({self.reagent.name} from {self.source.id})"
            )
            return Status.FAILURE
        self.feedback_message = f"poured {poured:.2f} g of {self.reagent.name} (target {self.mass_g:.2f} g" + (
            ": the controller stopped short)" if short else ")"
        )
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and hasattr(self, "q0"):
            # interrupted: hold the wrist still (an arm that refuses is a fault the executive's halt records)
            self.backend.arm.set_joint_velocities(np.zeros(len(self.q0)))


def _is_scale(device) -> bool:
    return "scale" in device.roles or "balance" in device.roles


def _liquid_ml(pour_args: dict, lab) -> float:
    """The volume of liquid a planned pour adds (0 for a solid or an unknown reagent: it dissolves or packs)."""
    try:
        reagent = substance(pour_args.get("reagent") or _main_content(lab.vessels[pour_args["vessel"]]))
    except ChembtError:
        return 0.0
    if reagent.phase != "liquid":
        return 0.0
    if pour_args.get("target_ml") is not None:
        return float(pour_args["target_ml"])
    return float(pour_args.get("target_g") or 0.0) / reagent.density_g_per_ml


def _layout_mass_g(vessel, reagent) -> float | None:
    """How much of ``reagent`` the layout says ``vessel`` holds (g), or None when it lists none of it."""
    contents = vessel.contents
    for name, ml in contents.liquids.items():
        if substance(name).name == reagent.name:
            return ml * reagent.density_g_per_ml
    for name, g in contents.solids.items():
        if substance(name).name == reagent.name:
            return g
    return None


def _main_content(vessel) -> str:
    contents = vessel.contents
    if contents.liquids:
        return max(contents.liquids, key=contents.liquids.get)
    if contents.solids:
        return max(contents.solids, key=contents.solids.get)
    raise DeviceError(f"pour: {vessel.id} holds nothing according to the layout; name the reagent")
