"""The real lab: the Panda through franky, the camera through OpenCV, devices through chembt.devices.

Nothing moves until :meth:`RealBackend.preflight` has seen every part answer: each device
identifies itself and gives readings, the camera gives a frame, the arm reports its joint
state. A dry run (:func:`dry_run`) does the same checks on the devices and the camera,
checks the plan's temperatures against the vessels' limits, and never sends a command that
changes anything. On any abort :meth:`RealBackend.safe_stop` switches every heater and
motor off and halts the arm; the IKA's own watchdog, armed before any heating, covers a
lost link.

franky (PyPI ``franky-control``, the extra ``chembt[franka]``) is imported only when the arm
is connected, so everything else works without it.

panda8: joints 1-7 go through franky and joint 8 through the Dynamixel wrist servo of the
layout's ``robot.servo`` (:class:`chembt.devices.dynamixel.WristServo`), joined by
:class:`Panda8Arm`. A safe stop halts the servo with its torque on, so a held vessel is not
dropped or tipped (see :meth:`WristServo.stop`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from chembt.backends.base import (Arm, Backend, Camera, CameraIntrinsics, Clock, Gripper,
                                  Hotplate, Image, JointState)
from chembt.errors import ChembtError, DeviceError, Diagnostic, InputError, Location
from chembt.motion.trajectory import Trajectory

FRANKY_HINT = "the real arm needs franky: pip install 'chembt[franka]' (PyPI franky-control)"
WAYPOINT_DT_S = 0.05  # trajectory samples handed to franky's motion generator


class WallClock(Clock):
    """Seconds since the backend was opened, on the monotonic wall clock."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0


def import_franky():
    """franky, or a DeviceError that says how to install it."""
    try:
        import franky
    except ImportError:
        raise DeviceError(FRANKY_HINT) from None
    return franky


def waypoint_samples(trajectory: Trajectory, step_s: float = WAYPOINT_DT_S):
    """(position, velocity, minimum milliseconds since the previous one) every ``step_s``,
    ending at rest on the trajectory's last sample: what franky's waypoint motion is given."""
    times = list(np.arange(step_s, trajectory.duration, step_s)) + [trajectory.duration]
    samples, previous = [], 0.0
    for t in times:
        if t <= previous and samples:
            continue
        index = min(int(round(t / trajectory.dt)), len(trajectory.positions) - 1)
        last = t >= trajectory.duration
        velocity = np.zeros(trajectory.positions.shape[1]) if last else np.asarray(trajectory.velocities[index], float)
        samples.append((trajectory.sample(t), velocity, max(1, int(math.ceil((t - previous) * 1000 - 1e-6)))))
        previous = t
    return samples


class FrankyArm(Arm):
    """The Panda's 7 joints through franky.

    ``follow`` hands franky a dense list of joint waypoints (position and velocity every
    ``WAYPOINT_DT_S``, each with its minimum time), so franky's generator stays on the
    planned path at the planned pace; ``set_joint_velocities`` is a short velocity motion
    renewed on every call.
    """

    def __init__(self, robot_ip: str, joint_names, clock: Clock, dynamics_factor: float = 0.2):
        self.device_id = "arm"
        self.joint_names = tuple(joint_names)
        self._clock = clock
        self._franky = import_franky()
        try:
            self._robot = self._franky.Robot(robot_ip)
            self._robot.recover_from_errors()
            self._robot.relative_dynamics_factor = dynamics_factor
        except Exception as exc:  # franky raises its own types for network and FCI errors
            raise DeviceError(f"arm at {robot_ip}: cannot connect through franky ({exc})") from None
        self.robot_ip = robot_ip

    def joint_state(self) -> JointState:
        state = self._robot.current_joint_state
        return JointState(self.joint_names, np.asarray(state.position, float), np.asarray(state.velocity, float),
                          self._clock.now())

    def follow(self, trajectory: Trajectory) -> None:
        if tuple(trajectory.joint_names[:7]) != self.joint_names[:7]:
            raise DeviceError(f"arm: trajectory joints {trajectory.joint_names} are not {self.joint_names}")
        if len(trajectory.joint_names) > 7:
            raise DeviceError("arm: franky drives joints 1-7 only; panda8's servo_joint goes through Panda8Arm")
        start = self.joint_state().positions
        if np.max(np.abs(np.asarray(trajectory.positions[0]) - start)) > 0.01:
            raise DeviceError("arm: the trajectory does not start at the arm's configuration (> 0.01 rad)")
        f = self._franky
        waypoints = [f.JointWaypoint(f.JointState(q.tolist(), v.tolist()), minimum_time=f.Duration(ms))
                     for q, v, ms in waypoint_samples(trajectory)]
        self._emit("arm_follow", duration_s=trajectory.duration, waypoints=len(waypoints), stamp=self._clock.now())
        self._robot.move(f.JointWaypointMotion(waypoints), asynchronous=True)

    def is_following(self) -> bool:
        return bool(self._robot.poll_motion())

    def set_joint_velocities(self, velocities: np.ndarray) -> None:
        f = self._franky
        self._robot.move(f.JointVelocityMotion(np.asarray(velocities, float).tolist(), duration=f.Duration(100)),
                         asynchronous=True)

    def stop(self) -> None:
        self._robot.move(self._franky.JointStopMotion(), asynchronous=True)
        self._emit("arm_stop", stamp=self._clock.now())


class Panda8Arm(Arm):
    """panda8 on the bench: joints 1-7 through ``arm7`` (franky), joint 8 through the servo.

    ``follow`` starts both at once on the same clock: franky gets the first 7 columns, the
    servo streams the 8th as goal positions (:meth:`WristServo.follow`); the motion lasts
    until both are done. ``set_joint_velocities`` sends the 8th velocity to the servo in
    velocity mode. A servo failure while following stops the arm too and is raised here.
    """

    def __init__(self, arm7: Arm, servo, clock: Clock, joint_names):
        self.device_id = "arm"
        self.arm7, self.servo, self._clock = arm7, servo, clock
        self.joint_names = tuple(joint_names)
        if len(self.joint_names) != 8:
            raise ValueError(f"Panda8Arm needs 8 joint names, got {self.joint_names}")

    def joint_state(self) -> JointState:
        state = self.arm7.joint_state()
        q8, v8, _ = self.servo.joint_state()
        return JointState(self.joint_names, np.append(np.asarray(state.positions, float)[:7], q8),
                          np.append(np.asarray(state.velocities, float)[:7], v8), self._clock.now())

    def follow(self, trajectory: Trajectory) -> None:
        if tuple(trajectory.joint_names) != self.joint_names:
            raise DeviceError(f"arm: trajectory joints {trajectory.joint_names} are not {self.joint_names}")
        q8 = self.servo.joint_state()[0]
        if abs(float(trajectory.positions[0, 7]) - q8) > 0.01:
            raise DeviceError(f"arm: the trajectory starts servo_joint at {trajectory.positions[0, 7]:.3f} rad, "
                              f"the servo is at {q8:.3f} rad (> 0.01 rad)")
        arm_part = Trajectory(list(self.joint_names[:7]), trajectory.dt, trajectory.positions[:, :7],
                              trajectory.velocities[:, :7], dict(trajectory.meta))
        times = np.arange(len(trajectory.positions)) * trajectory.dt
        self.servo.prepare_follow(trajectory.positions[:, 7])  # any mode change before the arm moves
        self.arm7.follow(arm_part)
        try:
            self.servo.follow(times, trajectory.positions[:, 7], start=self._clock.now())
        except ChembtError:
            self.arm7.stop()
            raise

    def _servo_failed(self) -> None:
        error = self.servo.stream_error
        if error is not None:
            self.servo.stream_error = None
            self.arm7.stop()
            raise DeviceError(f"arm: servo_joint stopped following, the arm was stopped: {error}")

    def is_following(self) -> bool:
        following = self.servo.is_following()
        self._servo_failed()
        return bool(self.arm7.is_following()) or following

    def set_joint_velocities(self, velocities: np.ndarray) -> None:
        velocities = np.asarray(velocities, float)
        if velocities.shape != (8,):
            raise DeviceError(f"arm: panda8 takes 8 joint velocities, got shape {velocities.shape}")
        self.servo.set_velocity(float(velocities[7]))
        self.arm7.set_joint_velocities(velocities[:7])

    def stop(self) -> None:
        try:
            self.servo.stop()
        finally:
            self.arm7.stop()


class FrankyGripper(Gripper):
    """The Franka Hand through franky; ``close`` grasps with a moderate force."""

    def __init__(self, robot_ip: str, speed: float = 0.05, force: float = 20.0):
        self.device_id = "gripper"
        self._franky = import_franky()
        self._gripper = self._franky.Gripper(robot_ip)
        self.speed, self.force = speed, force
        self._future = None

    def open(self) -> None:
        self._future = self._gripper.open_async(self.speed)

    def close(self) -> None:
        self._future = self._gripper.grasp_async(0.0, self.speed, self.force, epsilon_outer=0.1)

    def is_moving(self) -> bool:
        return self._future is not None and not self._future.wait(0)

    def holding(self) -> bool:
        return bool(self._gripper.is_grasped)

    def width(self) -> float:
        return float(self._gripper.width)


class OpenCVCamera(Camera):
    """A USB or network camera through ``cv2.VideoCapture`` (a device index, a path or a URL)."""

    def __init__(self, source, spec, clock: Clock, pose_fn=None):
        import cv2

        self.device_id = "camera"
        self.source = source
        self.spec = spec
        self._clock = clock
        self._pose_fn = pose_fn
        self._capture = cv2.VideoCapture(source)
        if not self._capture.isOpened():
            raise DeviceError(f"camera {source!r}: OpenCV cannot open it")

    def capture(self) -> Image:
        import cv2

        ok, frame = self._capture.read()
        if not ok or frame is None:
            raise DeviceError(f"camera {self.source!r}: no frame")
        rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        if rgb.shape[:2] != (self.spec.height, self.spec.width):
            raise DeviceError(f"camera {self.source!r}: frames are {rgb.shape[1]}x{rgb.shape[0]}, "
                              f"the layout says {self.spec.width}x{self.spec.height}")
        return Image(rgb, self._clock.now())

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.spec.width, self.spec.height, np.asarray(self.spec.K, float))

    def pose(self) -> np.ndarray:
        if self._pose_fn is None:
            raise DeviceError("camera: its pose needs the arm's joint states (no arm connected)")
        return self._pose_fn()

    def close(self) -> None:
        self._capture.release()


@dataclass
class Check:
    """One preflight item: what was checked, whether it passed, what it said."""

    part: str
    ok: bool
    detail: str

    def __str__(self) -> str:
        return f"{'ok  ' if self.ok else 'FAIL'} {self.part}: {self.detail}"


def _hotplate_limits(lab) -> dict[str, tuple[float, str]]:
    """Per hotplate: the lowest temperature limit of it and the vessels standing on it, and whose it is."""
    limits = {}
    for device in lab.devices.values():
        if device.model != "ika_ret_control_visc":
            continue
        limit = (device.max_temperature_c if device.max_temperature_c is not None else 340.0,
                 f"devices.{device.id}.max_temperature")
        for vessel in lab.vessels.values():
            if vessel.support == device.id and vessel.max_temperature_c < limit[0]:
                limit = (vessel.max_temperature_c, f"vessels.{vessel.id}.max_temperature")
        limits[device.id] = limit
    return limits


def open_devices(lab, clock: Clock, on_event=None, polled: bool = False) -> dict:
    """A driver for every device of ``lab``; a device left on ``port: sim`` is an input error.

    ``polled`` wraps each driver so its readings are polled on a thread and reads return at
    once (chembt.devices.polled), as a run needs; checks read synchronously.
    """
    from chembt.devices.ika import IkaRetControlVisc
    from chembt.devices.polled import PolledBalance, PolledHotplate
    from chembt.devices.sartorius import SartoriusEntris

    problems = [Diagnostic(Location(str(lab.path), device.line, key=f"devices.{device.id}.port"),
                           f"the real backend needs a serial port for {device.id!r}, not 'sim'")
                for device in lab.devices.values() if device.port == "sim"]
    if problems:
        raise InputError(problems)
    limits = _hotplate_limits(lab)
    opened: dict = {}
    try:
        for device in lab.devices.values():
            if device.model == "ika_ret_control_visc":
                driver = IkaRetControlVisc(device.port, settings=device.serial, device_id=device.id,
                                           max_temperature_c=limits[device.id][0], clock=clock, on_event=on_event)
                driver.limit_source = limits[device.id][1]
                driver = PolledHotplate(driver) if polled else driver
            elif device.model == "sartorius_entris":
                driver = SartoriusEntris(device.port, settings=device.serial, device_id=device.id,
                                         clock=clock, on_event=on_event)
                driver = PolledBalance(driver) if polled else driver
            else:
                raise InputError(Diagnostic(Location(str(lab.path), device.line, key=f"devices.{device.id}.model"),
                                            f"no real driver for model {device.model!r}"))
            opened[device.id] = driver
    except ChembtError:
        for driver in opened.values():
            driver.close()
        raise
    return opened


def check_devices(devices: dict) -> list[Check]:
    """Each device identifies itself and reads; reads only, nothing is switched."""
    checks = []
    for device_id, driver in devices.items():
        try:
            identity = driver.identify()
            if isinstance(driver, Hotplate):
                readings = [driver.read_plate_temperature(), driver.read_probe_temperature(),
                            driver.read_stir_speed(), driver.read_weight()]
            else:
                readings = [driver.read()]
            shown = ", ".join(f"{r.value:g} {r.unit}" for r in readings)
            checks.append(Check(device_id, True, f"{identity} on {driver.port}: {shown}"))
        except ChembtError as exc:
            checks.append(Check(device_id, False, str(exc)))
    return checks


def open_servo(lab, clock: Clock):
    """(panda8's WristServo on the layout's ``robot.servo`` port, None) or (None, why not)."""
    from chembt.devices.dynamixel import SETTINGS, WristServo

    spec = lab.robot.servo
    try:
        settings = replace(SETTINGS, baudrate=spec.baudrate, timeout_s=spec.timeout_s)
        return WristServo(spec.port, spec.id, settings, clock=clock), None
    except DeviceError as exc:
        return None, str(exc)


def check_servo(servo, error: str | None = None) -> Check:
    """panda8's wrist servo answers PING, is an XM540-W150, has no hardware error and stands
    within the joint's limits. Reads only."""
    if servo is None:
        return Check("servo", False, error or "no robot.servo in the layout for panda8's 8th joint")
    try:
        return Check("servo", True, servo.check())
    except ChembtError as exc:
        return Check("servo", False, str(exc))


def check_camera(camera: Camera | None, error: str | None = None) -> Check:
    if camera is None:
        return Check("camera", False, error or "no camera")
    try:
        image = camera.capture()
        return Check("camera", True, f"{image.rgb.shape[1]}x{image.rgb.shape[0]} frame")
    except ChembtError as exc:
        return Check("camera", False, str(exc))


def check_plan_temperatures(lab, plan) -> list[Check]:
    """Every temperature a plan's actions ask for, against the limits of the vessel it names
    (and the hotplate it stands on), or of every hotplate and its vessels when it names none."""
    limits = _hotplate_limits(lab)
    if not limits or plan is None:
        return []
    checks = []
    for goal in plan.goals:
        for item in goal.items:
            for action in ([item] if hasattr(item, "args") else [*item.body, item.until]):
                vessel = lab.vessels.get(action.args.get("vessel"))
                if vessel is not None:
                    limit = (vessel.max_temperature_c, f"vessels.{vessel.id}.max_temperature")
                    limit = min(limit, limits.get(vessel.support, limit))
                else:
                    limit = min(limits.values())
                for key, value in action.args.items():
                    if "temperature" in key and isinstance(value, (int, float)):
                        ok = value <= limit[0]
                        checks.append(Check(f"plan {goal.step}: {action.name}", ok,
                                            f"{key} {value:g} °C {'within' if ok else 'above'} {limit[0]:g} °C ({limit[1]})"))
    return checks


def failed(checks: list[Check]) -> DeviceError | None:
    bad = [c for c in checks if not c.ok]
    if not bad:
        return None
    return DeviceError("preflight failed, nothing was started:\n" + "\n".join(f"  {c.part}: {c.detail}" for c in bad))


class RealBackend(Backend):
    """The bench: franky arm and gripper, OpenCV camera, IKA and Sartorius drivers from the layout.

    ``robot_ip`` None opens no arm (dry runs). Use it as a context manager: leaving the
    block by an exception calls :meth:`safe_stop` before the ports close.
    """

    real_time = True

    def __init__(self, lab, robot_ip: str | None = None, camera_source=0, on_event=None, polled: bool = True):
        from chembt.robots import load_robot

        servo_port = lab.robot.servo
        if lab.robot.model == "panda8" and servo_port is None and robot_ip is not None:
            raise InputError(Diagnostic(Location(str(lab.path), key="robot.servo"),
                                        "robot.model panda8 needs robot.servo: {port, baudrate, id} for the "
                                        "Dynamixel wrist servo that drives its 8th joint"))
        self.lab = lab
        self.clock = WallClock()
        self.devices = open_devices(lab, self.clock, on_event, polled=polled)
        self.robot = load_robot(lab.robot.model)
        self.arm = self.gripper = self.servo = None
        self.arm_error = self.camera_error = self.servo_error = None
        if servo_port is not None:
            self.servo, self.servo_error = open_servo(lab, self.clock)
        if robot_ip is not None:
            try:
                self.arm = FrankyArm(robot_ip, self.robot.joint_names[:7], self.clock)
                self.gripper = FrankyGripper(robot_ip)
            except DeviceError as exc:
                self.arm_error = str(exc)
            if self.arm is not None and self.robot.dof == 8:
                self.arm = Panda8Arm(self.arm, self.servo, self.clock, self.robot.joint_names) \
                    if self.servo is not None else None
                self.arm_error = self.arm_error if self.arm is not None else f"servo: {self.servo_error}"
        else:
            self.arm_error = "no robot address given"
        try:
            self.camera = OpenCVCamera(camera_source, lab.camera, self.clock, self._camera_pose)
        except DeviceError as exc:
            self.camera, self.camera_error = None, str(exc)
        self.set_event_sink(on_event)

    def set_event_sink(self, sink) -> None:
        for part in (self.arm, self.gripper, self.camera, self.servo, *self.devices.values()):
            if part is not None:  # a dry run has no arm
                part.on_event = sink

    def _camera_pose(self) -> np.ndarray:
        q = self.arm.joint_state().positions
        return self.lab.robot.base @ self.robot.fk(q, self.lab.camera.link) @ self.lab.camera.T_link_camera

    def preflight(self, require_arm: bool = True) -> list[Check]:
        """Every part answers, or a DeviceError listing each one that did not (nothing started)."""
        checks = check_devices(self.devices)
        checks.append(check_camera(self.camera, self.camera_error))
        if self.robot.dof == 8 and (self.servo is not None or self.servo_error or require_arm):
            checks.append(check_servo(self.servo, self.servo_error))
        if require_arm:
            if self.arm is None:
                checks.append(Check("arm", False, self.arm_error or "no arm"))
            else:
                try:
                    state = self.arm.joint_state()
                    inside = self.robot.within_limits(state.positions[: self.robot.dof], tolerance=1e-3)
                    checks.append(Check("arm", inside, f"{len(state.positions)} joints at "
                                        f"{np.round(state.positions, 3).tolist()}" + ("" if inside else " (outside limits)")))
                except Exception as exc:  # franky errors are not ChembtErrors
                    checks.append(Check("arm", False, f"no joint state ({exc})"))
        error = failed(checks)
        if error is not None:
            raise error
        return checks

    def step(self, dt: float) -> None:
        """Real hardware moves on its own; the loop feeds the device watchdogs and hands the
        pollers' events to the record on this (the run's) thread."""
        for device in self.devices.values():
            if isinstance(device, Hotplate):
                device.keepalive()
            if hasattr(device, "drain_events"):
                device.drain_events()
        if self.servo is not None:
            self.servo.guard()  # velocity mode: the servo's own position limits do not apply

    def safe_stop(self) -> None:
        for device in self.devices.values():
            device.safe_off()
        if self.servo is not None:
            try:
                self.servo.stop()  # torque stays on: a held vessel is neither dropped nor tipped
            except Exception:  # the servo may be the part that failed
                pass
        if self.arm is not None:
            try:
                self.arm.stop()
            except Exception:  # the arm may be the part that failed
                pass

    def close(self) -> None:
        for device in self.devices.values():
            device.close()
        if self.servo is not None:
            self.servo.close()
        if self.camera is not None:
            self.camera.close()

    def __enter__(self) -> "RealBackend":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.safe_stop()
        self.close()


def dry_run(lab, plan=None, camera_source=0, on_event=None) -> list[Check]:
    """``chembt run --backend real --dry-run``: the devices answer, the camera sees, the plan's
    temperatures are within the vessels' limits. Nothing moves, heats or stirs."""
    checks: list[Check] = []
    backend = RealBackend(lab, robot_ip=None, camera_source=camera_source, on_event=on_event, polled=False)
    try:
        checks = check_devices(backend.devices)
        checks.append(check_camera(backend.camera, backend.camera_error))
        if backend.servo is not None or backend.servo_error:
            checks.append(check_servo(backend.servo, backend.servo_error))
        checks += check_plan_temperatures(lab, plan)
    finally:
        backend.close()
    error = failed(checks)
    if error is not None:
        raise error
    return checks


__all__ = ["Check", "RealBackend", "WallClock", "FrankyArm", "FrankyGripper", "OpenCVCamera", "Panda8Arm",
           "dry_run", "open_devices", "open_servo", "check_devices", "check_servo", "check_plan_temperatures"]
