"""The real lab composed from its drivers (all in chembt.devices): the Panda through franky, the
camera through OpenCV, the IKA and the Sartorius over serial.

Nothing moves until :meth:`RealBackend.preflight` has seen every part answer: each device
identifies itself and gives readings, the camera gives a frame, the arm reports its joint
state. A dry run (:func:`dry_run`) does the same checks on the devices and the camera,
checks the plan's temperatures against the vessels' limits, and never sends a command that
changes anything. On any abort :meth:`RealBackend.safe_stop` switches every heater and
motor off and halts the arm; the IKA's own watchdog, armed before any heating, covers a
lost link.

franky (PyPI ``franky-control``, the extra ``chembt[franka]``) is imported only when the arm
is connected (chembt.devices.franka), so everything else works without it.

panda8: joints 1-7 go through franky and joint 8 through the Dynamixel wrist servo of the
layout's ``robot.servo`` (:class:`chembt.devices.dynamixel.WristServo`), joined by
:class:`chembt.devices.panda8.Panda8Arm`. A safe stop halts the servo with its torque on, so a held vessel is not
dropped or tipped (see :meth:`WristServo.stop`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from chembt.capabilities import (
    Backend,
    Camera,
    Clock,
    StopFailure,
    TemperatureController,
    WallClock,
    stop_devices,
    stop_part,
)
from chembt.devices.dynamixel import SETTINGS as SERVO_SETTINGS
from chembt.devices.dynamixel import WristServo
from chembt.devices.franka import FRANKY_HINT, FrankyArm, FrankyGripper, import_franky, waypoint_samples
from chembt.devices.ika import IkaRetControlVisc
from chembt.devices.opencv_camera import OpenCVCamera
from chembt.devices.panda8 import Panda8Arm
from chembt.devices.polled import PolledBalance, PolledHotplate
from chembt.devices.sartorius import SartoriusEntris
from chembt.errors import ChembtError, DeviceError, Diagnostic, InputError, Location
from chembt.robots import load_robot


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
        limit = (
            device.max_temperature_c if device.max_temperature_c is not None else 340.0,
            f"devices.{device.id}.max_temperature",
        )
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
    problems = [
        Diagnostic(
            Location(str(lab.path), device.line, key=f"devices.{device.id}.port"),
            f"the real backend needs a serial port for {device.id!r}, not 'sim'",
        )
        for device in lab.devices.values()
        if device.port == "sim" and device.sila is None
    ]
    if problems:
        raise InputError(problems)
    limits = _hotplate_limits(lab)
    opened: dict = {}
    try:
        for device in lab.devices.values():
            if device.sila is not None:  # its SiLA 2 server, through the same capabilities (chembt.sila.client)
                from chembt.sila.client import open_sila_device  # sila2 only for layouts that name a server

                driver = open_sila_device(
                    device.id,
                    device.model,
                    device.sila.host,
                    device.sila.port,
                    device.sila.ca,
                    device.sila.insecure,
                    limits.get(device.id, (None,))[0],
                    clock,
                    on_event,
                )
                driver = (
                    (PolledHotplate if device.model == "ika_ret_control_visc" else PolledBalance)(driver)
                    if polled
                    else driver
                )
            elif device.model == "ika_ret_control_visc":
                driver = IkaRetControlVisc(
                    device.port,
                    settings=device.serial,
                    device_id=device.id,
                    max_temperature_c=limits[device.id][0],
                    clock=clock,
                    on_event=on_event,
                )
                driver.limit_source = limits[device.id][1]
                driver = PolledHotplate(driver) if polled else driver
            elif device.model == "sartorius_entris":
                driver = SartoriusEntris(
                    device.port, settings=device.serial, device_id=device.id, clock=clock, on_event=on_event
                )
                driver = PolledBalance(driver) if polled else driver
            else:
                raise InputError(
                    Diagnostic(
                        Location(str(lab.path), device.line, key=f"devices.{device.id}.model"),
                        f"no real driver for model {device.model!r}",
                    )
                )
            opened[device.id] = driver
    except ChembtError:
        for driver in opened.values():
            driver.close()
        raise
    return opened


def device_reads(driver) -> list:
    """Every read a device offers, by capability (what a check shows of it)."""
    reads = []
    if isinstance(driver, TemperatureController):
        reads += [driver.read_plate_temperature, driver.read_probe_temperature]
    if hasattr(driver, "read_stir_speed"):
        reads.append(driver.read_stir_speed)
    if hasattr(driver, "read_weight"):
        reads.append(driver.read_weight)
    return reads


def check_devices(devices: dict) -> list[Check]:
    """Each device identifies itself and reads; reads only, nothing is switched."""
    checks = []
    for device_id, driver in devices.items():
        try:
            identity = driver.identify()
            readings = [read() for read in device_reads(driver)]
            shown = ", ".join(f"{r.value:g} {r.unit}" for r in readings)
            checks.append(Check(device_id, True, f"{identity} on {driver.port}: {shown}"))
        except ChembtError as exc:
            checks.append(Check(device_id, False, str(exc)))
    return checks


def open_servo(lab, clock: Clock):
    """(panda8's WristServo on the layout's ``robot.servo`` port, None) or (None, why not)."""
    spec = lab.robot.servo
    try:
        settings = replace(SERVO_SETTINGS, baudrate=spec.baudrate, timeout_s=spec.timeout_s)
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
            for action in [item] if hasattr(item, "args") else [*item.body, item.until]:
                vessel = lab.vessels.get(action.args.get("vessel"))
                if vessel is not None:
                    limit = (vessel.max_temperature_c, f"vessels.{vessel.id}.max_temperature")
                    limit = min(limit, limits.get(vessel.support, limit))
                else:
                    limit = min(limits.values())
                for key, value in action.args.items():
                    if "temperature" in key and isinstance(value, (int, float)):
                        ok = value <= limit[0]
                        checks.append(
                            Check(
                                f"plan {goal.step}: {action.name}",
                                ok,
                                f"{key} {value:g} °C {'within' if ok else 'above'} {limit[0]:g} °C ({limit[1]})",
                            )
                        )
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
        servo_port = lab.robot.servo
        if lab.robot.model == "panda8" and servo_port is None and robot_ip is not None:
            raise InputError(
                Diagnostic(
                    Location(str(lab.path), key="robot.servo"),
                    "robot.model panda8 needs robot.servo: {port, baudrate, id} for the "
                    "Dynamixel wrist servo that drives its 8th joint",
                )
            )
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
                self.arm = (
                    Panda8Arm(self.arm, self.servo, self.clock, self.robot.joint_names)
                    if self.servo is not None
                    else None
                )
                self.arm_error = self.arm_error if self.arm is not None else f"servo: {self.servo_error}"
        else:
            self.arm_error = "no robot address given"
        try:
            self.camera: OpenCVCamera | None = OpenCVCamera(camera_source, lab.camera, self.clock, self._camera_pose)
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
                    checks.append(
                        Check(
                            "arm",
                            inside,
                            f"{len(state.positions)} joints at "
                            f"{np.round(state.positions, 3).tolist()}" + ("" if inside else " (outside limits)"),
                        )
                    )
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
            if hasattr(device, "keepalive"):
                device.keepalive()
            if hasattr(device, "drain_events"):
                device.drain_events()
        if self.servo is not None:
            self.servo.guard()  # velocity mode: the servo's own position limits do not apply

    def safe_stop(self) -> list[StopFailure]:
        """Every heater and motor off, the servo held (torque stays on: a held vessel is neither
        dropped nor tipped), the arm halted. Never raises: returns each stop that failed."""
        failures = stop_devices(self.devices)
        failures += stop_part("servo", "servo", self.servo, "moving")
        failures += stop_part("arm", "arm", self.arm, "moving")
        return failures

    def close(self) -> None:
        for device in self.devices.values():
            device.close()
        if self.servo is not None:
            self.servo.close()
        if self.camera is not None:
            self.camera.close()

    def __enter__(self) -> RealBackend:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            for failure in self.safe_stop():  # the error that ends the block says which part may still be on
                if hasattr(exc, "add_note"):  # Python 3.11+
                    exc.add_note(f"warning: {failure}")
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


# FRANKY_HINT, import_franky, waypoint_samples and the driver classes are re-exported for code that imported them here
__all__ = [
    "Check",
    "RealBackend",
    "WallClock",
    "FrankyArm",
    "FrankyGripper",
    "OpenCVCamera",
    "Panda8Arm",
    "FRANKY_HINT",
    "import_franky",
    "waypoint_samples",
    "dry_run",
    "open_devices",
    "open_servo",
    "check_devices",
    "check_servo",
    "check_plan_temperatures",
]
