"""The simulated lab as a :class:`chembt.capabilities.Backend`: what skills run on by default.

A kinematic arm that follows the commanded trajectory or joint velocities exactly (and,
like a real Franka, refuses commands outside its limits), a gripper whose grasp succeeds
or fails from the geometry between its fingers, the devices' simulated twins (or, with
``devices_over_serial``, the real drivers talking to the byte-exact emulators over a
pseudo-terminal), and the in-hand camera rendered by pybullet. The physics of pouring,
dissolving, heating and weighing runs in :mod:`chembt.sim.physics`; ground truth is only
in :attr:`SimBackend.truth`. Skills never get this object or its twins: a SkillContext holds
the backend as :func:`chembt.capabilities.skill_view` makes it (each part behind its capabilities).
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import cv2
import numpy as np

from chembt.capabilities import (
    Arm,
    Backend,
    Camera,
    CameraIntrinsics,
    Clock,
    Gripper,
    Image,
    JointState,
    TimedTrajectory,
    clip_region,
)
from chembt.devices.emulators.pty import serve_over_serial
from chembt.devices.ika import IkaRetControlVisc
from chembt.devices.sartorius import SartoriusEntris
from chembt.errors import DeviceError
from chembt.geometry import rot_z
from chembt.robots import load_robot
from chembt.sim import camera as cam
from chembt.sim.devices import SimBalance, SimHotplate
from chembt.sim.grasping import GraspOutcome, try_grasp
from chembt.sim.parameters import draw_parameters
from chembt.sim.physics import LabPhysics
from chembt.sim.scales import DelayedScale, SettlingBalance
from chembt.sim.thermal import HotplateThermal
from chembt.sim.truth import SimTruth
from chembt.sim.world import BUBBLES, SimWorld
from chembt.world.layout import Lab, load_lab

GRIPPER_MAX_M = 0.08
GRIPPER_SPEED_M_S = 0.1  # both fingers together
START_TOLERANCE_RAD = 0.02
LIMIT_TOLERANCE_RAD = 1e-3
VELOCITY_TOLERANCE = 1.05
MAX_SUBSTEP_S = 0.01
IDLE_SUBSTEP_S = 0.05  # while nothing moves; every model is exact or stable at this step
IDLE_TICK_S = 0.1  # the executive's period while nothing moves, is held or is in flight (see Backend.quiescent)
COLLISION_CHECK_EVERY = 10
CONTACT_DEPTH_M = 0.001  # touching is not a collision; a millimetre into something is
SETTLE_MAX_DROP_M = 0.03
SETTLE_MAX_TILT_RAD = math.radians(15.0)


SUPERSAMPLE = 2  # rendered pixels per image pixel along each axis (see SimCamera)


class SimClock(Clock):
    """Simulated time: advances only when the backend steps."""

    def __init__(self):
        self.t = 0.0

    def now(self) -> float:
        return self.t


class SimArm(Arm):
    device_id = "arm"

    def __init__(self, robot, clock: SimClock):
        self.robot = robot
        self.clock = clock
        self.joint_names = tuple(robot.joint_names)
        self.q = np.array(robot.home, dtype=float)
        self.qd = np.zeros(len(self.q))
        self._trajectory: TimedTrajectory | None = None
        self._t = 0.0
        self._velocity = np.zeros(len(self.q))
        self.moved = True

    def joint_state(self) -> JointState:
        return JointState(self.joint_names, self.q.copy(), self.qd.copy(), self.clock.now())

    def follow(self, trajectory: TimedTrajectory) -> None:
        if tuple(trajectory.joint_names) != self.joint_names:
            raise DeviceError(
                f"arm: trajectory joints {list(trajectory.joint_names)} are not this arm's {list(self.joint_names)}"
            )
        gap = np.abs(trajectory.positions[0] - self.q)
        if gap.max() > START_TOLERANCE_RAD:
            j = int(gap.argmax())
            raise DeviceError(
                f"arm: trajectory starts {gap[j]:.3f} rad from the current configuration at {self.joint_names[j]} "
                f"(at most {START_TOLERANCE_RAD} rad)"
            )
        low = trajectory.positions < self.robot.lower - LIMIT_TOLERANCE_RAD
        high = trajectory.positions > self.robot.upper + LIMIT_TOLERANCE_RAD
        if low.any() or high.any():
            i, j = np.argwhere(low | high)[0]
            raise DeviceError(
                f"arm: trajectory leaves the limits of {self.joint_names[j]} at t = {i * trajectory.dt:.2f} s "
                f"({trajectory.positions[i, j]:.3f} rad)"
            )
        fast = np.abs(trajectory.velocities) > VELOCITY_TOLERANCE * self.robot.velocity_limits
        if fast.any():
            i, j = np.argwhere(fast)[0]
            raise DeviceError(
                f"arm: trajectory exceeds the velocity limit of {self.joint_names[j]} at t = {i * trajectory.dt:.2f} s "
                f"({trajectory.velocities[i, j]:.2f} rad/s, limit {self.robot.velocity_limits[j]:.2f})"
            )
        self._trajectory = trajectory
        self._t = 0.0
        self._velocity[:] = 0.0
        self._emit(
            "command", command="follow", duration_s=trajectory.duration, samples=len(trajectory), stamp=self.clock.now()
        )

    def is_following(self) -> bool:
        return self._trajectory is not None

    def set_joint_velocities(self, velocities) -> None:
        v = np.asarray(velocities, dtype=float)
        if v.shape != self.q.shape:
            raise DeviceError(f"arm: {v.shape[0] if v.ndim else 0} joint velocities for {len(self.q)} joints")
        fast = np.abs(v) > VELOCITY_TOLERANCE * self.robot.velocity_limits
        if fast.any():
            j = int(np.argmax(fast))
            raise DeviceError(
                f"arm: {v[j]:.2f} rad/s exceeds the velocity limit of {self.joint_names[j]} ({self.robot.velocity_limits[j]:.2f})"
            )
        self._trajectory = None
        self._velocity = v.copy()

    def stop(self) -> None:
        self._trajectory = None
        self._velocity[:] = 0.0
        self.qd[:] = 0.0

    def advance(self, dt: float) -> None:
        if self._trajectory is not None:
            self._t += dt
            traj = self._trajectory
            self.q = traj.sample(self._t)
            if self._t >= traj.duration:
                self.qd = np.zeros(len(self.q))
                self._trajectory = None
            else:
                k = min(int(self._t / traj.dt), len(traj) - 1)
                self.qd = traj.velocities[k].copy()
            self.moved = True
        elif np.any(self._velocity):
            q = self.q + self._velocity * dt
            clipped = np.clip(q, self.robot.lower, self.robot.upper)
            stopped = clipped != q
            if stopped.any():
                self._velocity[stopped] = 0.0
                self._emit(
                    "limit", joints=[self.joint_names[j] for j in np.flatnonzero(stopped)], stamp=self.clock.now()
                )
            self.q = clipped
            self.qd = self._velocity.copy()
            self.moved = True
        elif np.any(self.qd):
            self.qd[:] = 0.0


class SimGripper(Gripper):
    device_id = "gripper"

    def __init__(self, backend: SimBackend):
        self._b = backend
        self._width = GRIPPER_MAX_M
        self._target = GRIPPER_MAX_M
        self._stop_at = 0.0
        self._held: str | None = None
        self._held_width = 0.0
        self._T_tcp_vessel: np.ndarray | None = None
        self._pending: GraspOutcome | None = None
        self._reason = "open"

    def open(self) -> None:
        self._target = GRIPPER_MAX_M
        self._stop_at = GRIPPER_MAX_M
        self._pending = None
        self._emit("command", command="open", stamp=self._b.clock.now())

    def close(self) -> None:
        candidates = {vid: v for vid, v in self._b.lab.vessels.items() if vid != self._held}
        outcome = try_grasp(self._b._T_world_tcp(), candidates, self._b._world.vessel_poses, self._width)
        if self._held is not None:
            outcome = None  # already holding: squeeze on
        self._pending = outcome
        self._target = 0.0
        self._stop_at = (
            outcome.width_m if outcome is not None and outcome.vessel_id else (self._held_width if self._held else 0.0)
        )
        if outcome is not None:
            self._reason = outcome.reason
        self._emit("command", command="close", stamp=self._b.clock.now())

    def is_moving(self) -> bool:
        goal = self._stop_at if self._target < self._width else self._target
        return abs(self._width - goal) > 1e-6

    def holding(self) -> bool:
        return self._held is not None and not self.is_moving()

    def width(self) -> float:
        return float(self._width)

    def advance(self, dt: float) -> None:
        step = GRIPPER_SPEED_M_S * dt
        if self._target < self._width:  # closing
            self._width = max(self._stop_at, self._width - step)
            if self._pending is not None and self._width <= self._stop_at + 1e-9:
                outcome, self._pending = self._pending, None
                if outcome.vessel_id is not None:
                    self._grab(outcome)
                else:
                    self._emit("grasp", holding=False, reason=outcome.reason, stamp=self._b.clock.now())
            self._b.arm.moved = True
        elif self._target > self._width:  # opening
            self._width = min(self._target, self._width + step)
            if self._held is not None and self._width > self._held_width + 0.002:
                self._b._release(self._held)
                self._held = None
            self._b.arm.moved = True

    def _grab(self, outcome) -> None:
        self._held = outcome.vessel_id
        self._held_width = outcome.width_m
        self._T_tcp_vessel = outcome.T_tcp_vessel
        self._b._physics.vessels[self._held].support = None
        self._emit("grasp", holding=True, vessel=self._held, stamp=self._b.clock.now())


class SimCamera(Camera):
    device_id = "camera"

    def __init__(self, backend: SimBackend):
        self._b = backend
        spec = backend.lab.camera
        self.spec = spec
        self._K = spec.K
        self._projection = self._projection_of(0, 0, spec.width, spec.height)

    def _projection_of(self, x0: int, y0: int, width: int, height: int) -> np.ndarray:
        """The projection that renders the pixels [x0, x0 + width) x [y0, y0 + height) of a frame, supersampled."""
        return cam.region_projection(self._K, x0, y0, width, height, self.spec.near_m, self.spec.far_m, SUPERSAMPLE)

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.spec.width, self.spec.height, self._K.copy())

    def pose(self) -> np.ndarray:
        b = self._b
        return b.lab.robot.base @ b.robot.fk(b.arm.q, self.spec.link) @ self.spec.T_link_camera

    def capture(self) -> Image:
        spec = self.spec
        rgb = self._b._render(self.pose(), self._projection, spec.width, spec.height)
        stamp = self._b.clock.now()
        self._emit("image", shape=list(rgb.shape), stamp=stamp)
        return Image(rgb, stamp)

    def capture_region(self, x0: int, y0: int, x1: int, y1: int) -> Image:
        """Only the region is rendered (the TinyRenderer's time goes with the pixels it fills: a close
        view took 0.53 s at full size, 0.14 s at a quarter of the pixels; a dish's square is a sixth of
        them), as those pixels of a full frame but for rasterised edges rounded the other way here and there."""
        x0, y0, x1, y1 = clip_region(x0, y0, x1, y1, self.spec.width, self.spec.height)
        rgb = self._b._render(self.pose(), self._projection_of(x0, y0, x1 - x0, y1 - y0), x1 - x0, y1 - y0)
        stamp = self._b.clock.now()
        self._emit("image", shape=list(rgb.shape), origin=[x0, y0], stamp=stamp)
        return Image(rgb, stamp, (x0, y0))


class SimBackend(Backend):
    """The simulated lab built from ``lab`` (a Lab or a layout path), randomised by ``seed``."""

    def __init__(
        self,
        lab,
        robot=None,
        seed: int = 0,
        gui: bool = False,
        devices_over_serial: bool = False,
        control_period: float = 0.01,
        idle_period: float = IDLE_TICK_S,
        faults: dict | None = None,
        devices_over_sila: bool = False,
    ):
        if not isinstance(lab, Lab):
            lab = load_lab(Path(lab))
        self.lab = lab
        if robot is None:
            robot = lab.robot.model
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.seed = int(seed)
        self.control_period = control_period
        self.idle_period = idle_period
        self.parameters = draw_parameters(lab, self.seed)
        self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, 11]))
        self._lock = threading.RLock()
        self.clock: SimClock = SimClock()
        self._world = SimWorld(lab, self.robot, self._initial_poses(), gui=gui)
        self._physics = LabPhysics(lab, self.parameters)
        self.arm: SimArm = SimArm(self.robot, self.clock)
        self.gripper: SimGripper = SimGripper(self)
        self.camera: SimCamera = SimCamera(self)
        self._twins = self._make_twins()
        self._servers = []
        self._faults = dict(faults or {})  # device id -> FaultInjector for its emulator (devices over serial)
        self.devices = dict(self._twins)
        if devices_over_serial or devices_over_sila:
            self.devices = self._serial_devices()
        if devices_over_sila:  # the serial drivers behind in-process SiLA 2 servers, reached through SiLA 2 clients
            from chembt.sila.loopback import serve_locally  # sila2 only when asked for

            self.devices, _, stop = serve_locally(
                self.devices, {d: self.lab.devices[d].model for d in self.devices}, self.clock
            )
            self._servers.append(stop)
        self._collision_events: list[dict] = []
        self._steps = 0
        self._wall_s = 0.0
        self._closed = False
        self.truth = SimTruth(self)
        self._sync_arm()

    # -- construction ----------------------------------------------------------------
    def _initial_poses(self) -> dict[str, np.ndarray]:
        poses = {}
        for vid, v in self.lab.vessels.items():
            off = self.parameters["poses"][vid]
            T = v.pose.copy()
            T[0, 3] += off["dx_m"]
            T[1, 3] += off["dy_m"]
            c, s = math.cos(off["dyaw_rad"]), math.sin(off["dyaw_rad"])
            T[:3, :3] = T[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
            poses[vid] = T
        return poses

    def _make_twins(self) -> dict[str, SimHotplate | SimBalance]:
        twins: dict[str, SimHotplate | SimBalance] = {}
        for did, device in self.lab.devices.items():
            load = self._physics.load_on(did)
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, 13, len(twins)]))
            if device.model == "ika_ret_control_visc":
                th = self.parameters["thermal"]
                thermal = HotplateThermal(
                    th["ambient_c"], th["plate_ramp_c_per_s"], th["plate_to_medium_w_per_k"], th["medium_loss_w_per_k"]
                )
                sc = self.parameters["ika_scale"]
                scale = DelayedScale(
                    sc["delay_s"],
                    sc["filter_s"],
                    sc["noise_g"],
                    sc["stir_noise_g_per_krpm"],
                    rng=rng,
                    initial_load_g=load,
                )
                twins[did] = SimHotplate(
                    did, self.clock, thermal, scale, rng, th["probe_offset_c"], device.max_temperature_c
                )
            elif device.model == "sartorius_entris":
                bc = self.parameters["balance"]
                twins[did] = SimBalance(
                    did,
                    self.clock,
                    SettlingBalance(bc["delay_s"], bc["settle_s"], bc["noise_g"], rng=rng, initial_load_g=load),
                )
        return twins

    def _serial_devices(self) -> dict:
        """Each twin behind its byte-exact emulator on a pty, driven by the real driver."""
        devices: dict[str, IkaRetControlVisc | SartoriusEntris] = {}
        for did, twin in self._twins.items():
            port, stop = serve_over_serial(twin, faults=self._faults.get(did), clock=self.clock, lock=self._lock)
            self._servers.append(stop)
            device = self.lab.devices[did]
            if device.model == "ika_ret_control_visc":
                assert isinstance(twin, SimHotplate)  # _make_twins made a hotplate twin for this model
                devices[did] = IkaRetControlVisc(
                    port, device.serial, device_id=did, max_temperature_c=twin.max_temperature_c, clock=self.clock
                )
            else:
                devices[did] = SartoriusEntris(port, device.serial, device_id=did, clock=self.clock)
        return devices

    # -- stepping ------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        if dt <= 0:
            return
        start = time.perf_counter()
        with self._lock:
            remaining = dt
            while remaining > 1e-12:
                limit = IDLE_SUBSTEP_S if self._idle() else MAX_SUBSTEP_S
                h = (
                    remaining
                    if remaining <= limit * (1 + 1e-9)
                    else min(limit, remaining / math.ceil(remaining / limit))
                )
                self._substep(h)
                remaining -= h
        for device in self.devices.values():  # drivers feed their device's watchdog, as RealBackend.step does;
            if hasattr(device, "keepalive"):  # outside the lock: the emulator's thread takes it to answer
                device.keepalive()
        self._wall_s += time.perf_counter() - start

    def quiescent(self) -> bool:
        return self._idle()

    def _idle(self) -> bool:
        """Nothing moves and nothing is in flight: the slow models (heat, dissolution, scales) take longer steps."""
        arm = self.arm
        return (
            arm._trajectory is None
            and not np.any(arm._velocity)
            and not self.gripper.is_moving()
            and self.gripper._held is None
            and not self._physics.parcels
        )

    def _substep(self, dt: float) -> None:
        self.clock.t += dt
        t = self.clock.t
        self.arm.advance(dt)
        self.gripper.advance(dt)
        moved = self.arm.moved
        if moved:
            self._sync_arm()
        held = self.gripper._held
        poses = self._world.vessel_poses
        if held is not None:
            if moved:
                T = self._T_world_tcp() @ self.gripper._T_tcp_vessel
                self._world.set_vessel_pose(held, T)
                self._physics.track_motion(held, T, t, dt)
            else:
                self._physics.settle_motion(held, dt)
        self._physics.pour_step(t, dt, poses, held)
        self._physics.land_parcels(t)
        stirring, hotplates = {}, {}
        for did, twin in self._twins.items():
            if isinstance(twin, SimHotplate):  # the balance twin has no heat or stirring to advance
                twin.advance(dt)
                hotplates[did] = twin.thermal
                vp = self._physics.vessel_on(did)
                if vp is not None and vp.vessel.stir_bar:
                    stirring[vp.vessel.id] = twin.stir_rpm
        self._physics.contents_step(dt, stirring, hotplates)
        for did, twin in self._twins.items():
            twin.scale.push(t, self._physics.load_on(did), dt)
            if isinstance(twin, SimHotplate):
                vp = self._physics.vessel_on(did)
                twin.medium_c = vp.contents.temperature_c if vp is not None and vp.contents.liquid_ml() > 0 else None
        self._steps += 1
        if moved and self._steps % COLLISION_CHECK_EVERY == 0:
            hits = [
                h
                for h in self._world.robot_contacts(ignore={held} if held else set())
                if h["distance_m"] < -CONTACT_DEPTH_M
            ]
            if held is not None:
                hits += self._world.vessel_contacts(held, margin=-CONTACT_DEPTH_M)
            for hit in hits:
                self._collision_events.append({"t": t, **hit})
        self.arm.moved = False

    def _sync_arm(self) -> None:
        self._world.set_arm(self.arm.q, self.gripper._width)

    def _T_world_tcp(self) -> np.ndarray:
        return self.lab.robot.base @ self.robot.fk(self.arm.q, "tcp")

    def _release(self, vid: str) -> None:
        """The fingers let go: the vessel settles on what is under it, or falls."""
        physics = self._physics
        physics.release_motion(vid)
        T = self._world.vessel_poses[vid].copy()
        support, z = self._support_under(T[:3, 3])
        drop = T[2, 3] - z
        tilt = math.acos(max(-1.0, min(1.0, T[2, 2])))
        yaw = math.atan2(T[1, 0], T[0, 0]) if abs(T[2, 0]) < 0.99 else 0.0
        upright = np.eye(4)
        upright[:3, :3] = rot_z(yaw)
        upright[:3, 3] = [T[0, 3], T[1, 3], z]
        if tilt <= SETTLE_MAX_TILT_RAD and drop <= SETTLE_MAX_DROP_M and support != "floor":
            self._world.set_vessel_pose(vid, upright)
            physics.vessels[vid].support = support
            self.gripper._emit("release", vessel=vid, on=support, drop_m=float(drop), stamp=self.clock.now())
            return
        # it falls and tips over: everything in it is spilled where it lands
        lying = upright.copy()
        lying[:3, :3] = upright[:3, :3] @ np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]])
        lying[2, 3] = z + self.lab.vessels[vid].radius_m
        self._world.set_vessel_pose(vid, lying)
        physics.vessels[vid].support = support
        physics.spill_everything(self.clock.now(), vid, list(T[:3, 3]))
        self.gripper._emit("release", vessel=vid, on=support, drop_m=float(drop), fell=True, stamp=self.clock.now())

    def _support_under(self, point) -> tuple[str, float]:
        device = self.lab.device_under(point)
        if device is not None and device.top_height_m > 0.0:
            return device.id, device.top_height_m
        t = self.lab.table
        if abs(point[0] - t.center_xy[0]) > t.size_m[0] / 2 or abs(point[1] - t.center_xy[1]) > t.size_m[1] / 2:
            return "floor", -0.75
        return "table", 0.0

    # -- rendering -------------------------------------------------------------------------
    def _render(self, T_world_camera: np.ndarray, projection: np.ndarray, width: int, height: int) -> np.ndarray:
        world, physics = self._world, self._physics
        bubbles = None
        for vid, vp in physics.vessels.items():
            c = vp.contents
            world.set_contents_look(vid, physics.surface_height(vid), physics.contents_rgba(vid))
            for did, twin in self._twins.items():
                if hasattr(twin, "stir_rpm") and vp.support == did and vp.vessel.stir_bar and c.liquid_ml() > 0:
                    bubbles = cam.bubble_points(
                        self._rng,
                        world.vessel_poses[vid],
                        physics.surface_height(vid),
                        vp.lip.radius_m,
                        twin.stir_rpm,
                        BUBBLES,
                    )
        world.show_bubbles(bubbles)
        light = dict(self.parameters["lighting"])
        rgb = world.render(
            width * SUPERSAMPLE, height * SUPERSAMPLE, cam.view_matrix(T_world_camera), projection, light
        )
        if SUPERSAMPLE > 1:
            rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
        return cam.add_sensor_noise(rgb, self._rng, light["flicker"], light["noise_dn"])

    # -- bookkeeping -----------------------------------------------------------------------
    @property
    def timing(self) -> dict:
        """Simulated and wall-clock seconds spent stepping (for a run's summary)."""
        return {"sim_time_s": self.clock.now(), "wall_time_s": self._wall_s, "steps": self._steps}

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for device in self.devices.values():
            closer = getattr(device, "close", None)
            if closer is not None and device not in self._twins.values():
                closer()  # a driver's close never raises (a port already gone is closed)
        for stop in self._servers:
            stop()
        self._world.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter exit modules may be gone; a finaliser must not raise
            pass
