"""Following a planned trajectory without blocking, and planning it again when asked.

Motion skills (constrained_move, pick, place) share this: start the backend's arm on the
trajectory, watch the joint states against the trajectory's samples every tick (a real
arm that is blocked or slips shows up as a tracking error), finish when the arm has
settled at the end, and on ``replan`` ask the motion planner for a new trajectory from
where the arm is now to the same goal (or a moved goal), with the same constraint.
"""

from __future__ import annotations

import numpy as np

from chembt.motion.trajectory import Trajectory
from chembt.robots import side_grasp

START_TOLERANCE_RAD = 1e-3  # what the backends accept as "starts at the current configuration"
TRACKING_TOLERANCE_RAD = 0.1
GOAL_TOLERANCE_RAD = 0.01


class TrackingError(Exception):
    """The arm left the trajectory; the message says by how much and where."""


class Follower:
    """One trajectory being followed by ``arm``, checked every tick."""

    def __init__(self, arm, clock, trajectory: Trajectory, tracking_tolerance: float = TRACKING_TOLERANCE_RAD):
        self.arm = arm
        self.clock = clock
        self.trajectory = trajectory
        self.tracking_tolerance = tracking_tolerance
        self.t0: float | None = None

    def start(self) -> None:
        self.arm.follow(self.trajectory)
        self.t0 = self.clock.now()

    def elapsed(self) -> float:
        return 0.0 if self.t0 is None else self.clock.now() - self.t0

    def poll(self) -> bool:
        """True once the arm settled at the end; raises TrackingError when it strayed."""
        q = np.asarray(self.arm.joint_state().positions, dtype=float)
        t = self.elapsed()
        expected = self.trajectory.sample(t)
        error = np.abs(q - expected)
        worst = int(np.argmax(error))
        if error[worst] > self.tracking_tolerance:
            raise TrackingError(
                f"{self.trajectory.joint_names[worst]} is {error[worst]:.3f} rad off the trajectory at t={t:.2f} s "
                f"(tolerance {self.tracking_tolerance} rad)"
            )
        if self.arm.is_following():
            return False
        final = np.abs(q - self.trajectory.positions[-1])
        return bool(np.max(final) <= GOAL_TOLERANCE_RAD) or t > self.trajectory.duration + 2.0

    def progress(self) -> tuple[float, float, str]:
        return (min(self.elapsed(), self.trajectory.duration), self.trajectory.duration, "s")


def concatenate(first: Trajectory, second: Trajectory) -> Trajectory:
    """``first`` then ``second`` (which starts where ``first`` ends, both at rest there)."""
    if first.dt != second.dt or list(first.joint_names) != list(second.joint_names):
        raise ValueError("trajectories to join must share joints and period")
    if np.max(np.abs(first.positions[-1] - second.positions[0])) > START_TOLERANCE_RAD:
        raise ValueError("the second trajectory does not start where the first ends")
    return Trajectory(
        list(first.joint_names),
        first.dt,
        np.vstack([first.positions, second.positions[1:]]),
        np.vstack([first.velocities, second.velocities[1:]]),
        dict(second.meta, joined=True),
    )


def starts_here(arm, trajectory: Trajectory) -> bool:
    q = np.asarray(arm.joint_state().positions, dtype=float)
    return bool(np.max(np.abs(q - trajectory.positions[0])) <= START_TOLERANCE_RAD)


def replan_trajectory(context, trajectory: Trajectory, goal: np.ndarray | None = None, time_budget: float = 2.0):
    """A new trajectory from the arm's configuration now to ``goal`` (default: the old end).

    Keeps the old trajectory's constraint (meta ``constrained``, ``tolerance_rad``,
    ``carrying_liquid``). Returns (trajectory or None, message).
    """
    planner = context.planner
    if planner is None:
        return None, "no motion planner in this run"
    q_now = np.asarray(context.backend.arm.joint_state().positions, dtype=float)
    meta = trajectory.meta or {}
    goal = trajectory.positions[-1] if goal is None else np.asarray(goal, dtype=float)
    result = planner.plan_to_config(
        q_now,
        goal,
        constrained=bool(meta.get("constrained", False)),
        tolerance=float(meta.get("tolerance_rad", 0.1)),
        carrying_liquid=meta.get("carrying_liquid"),
        time_budget=time_budget,
    )
    if not result.ok:
        return None, f"replanning failed ({getattr(result.reason, 'value', result.reason)}): {result.message}"
    return result.trajectory, "replanned"


def attach_held(context, vessel_id: str, grasp: dict | None = None) -> None:
    """Tell the planner's collision world that the hand now holds ``vessel_id`` (replans avoid with it)."""
    world = getattr(context.planner, "world", None)
    lab = context.lab
    if world is None or lab is None or vessel_id not in lab.vessels or getattr(world, "attached", None):
        return

    vessel = lab.vessels[vessel_id]
    height = float((grasp or {}).get("height_m", 0.5 * vessel.height_m))
    world.attach_vessel(vessel, side_grasp(vessel.radius_m, height))
    context.planner.scene_changed()


def detach_held(context) -> None:
    """The hand let go: the vessel stays in the planner's world where the arm put it."""
    world = getattr(context.planner, "world", None)
    if world is None or not getattr(world, "attached", None):
        return
    world.detach(np.asarray(context.backend.arm.joint_state().positions, dtype=float))
    context.planner.scene_changed()


def set_vessel_pose(planner, lab, vessel_id: str, bottom_pose) -> None:
    """Move a vessel in the planner's collision world to where it was seen (its bottom-centre pose)."""
    world = getattr(planner, "world", None)
    if world is None or lab is None or vessel_id not in lab.vessels or vessel_id not in world.names:
        return
    bottom = np.asarray(bottom_pose, dtype=float)
    centre = bottom.copy()
    centre[:3, 3] = bottom[:3, :3] @ np.array([0.0, 0.0, lab.vessels[vessel_id].height_m / 2]) + bottom[:3, 3]
    world.set_pose(vessel_id, centre)
    planner.scene_changed()
