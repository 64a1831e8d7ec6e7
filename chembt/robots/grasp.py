"""Where a grasped vessel sits in the hand: the ``grasped`` frame of a side grasp.

Frames (all right-handed):

* ``tcp``: between the fingertips; z is the gripper's approach, y the direction the
  fingers close along, x = y x z (Franka Hand convention).
* ``grasped``: the grasped vessel's frame; origin on the vessel's axis at the grasp
  height, z the vessel's up axis (vertical when the vessel is upright).

A side grasp of an upright cylinder of radius r approaches it horizontally, towards its
axis, with the fingers closing horizontally across a diameter: the vessel's axis passes
through the TCP (``depth`` moves it further along the approach), and the vessel's up axis
is the TCP's x axis. So, in TCP coordinates: grasped x = tcp z (approach, pointing into the
vessel), grasped y = -tcp y, grasped z = tcp x. The fingers then stand ``r`` either side
of the axis. For panda8 at servo angle 0 with the flange down, tcp x is up, so the vessel
is upright; turning the servo rolls tcp x about the approach and tilts the vessel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_OPENING_M = 0.08  # Franka Hand: 2 x 0.04 m finger travel


@dataclass(frozen=True)
class SideGrasp:
    """A side grasp: where the vessel is in the hand and how wide the fingers close."""

    radius_m: float
    height_m: float  # grasp height above the vessel's bottom
    T_tcp_grasped: np.ndarray
    T_grasped_bottom: np.ndarray  # the vessel's bottom centre (the layout's vessel pose) in the grasped frame
    finger_width_m: float  # distance between the fingers when closed on the vessel

    @property
    def T_tcp_bottom(self) -> np.ndarray:
        return self.T_tcp_grasped @ self.T_grasped_bottom


R_TCP_GRASPED = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])


def T_tcp_grasped(radius_m: float, height_m: float = 0.0, depth_m: float = 0.0) -> np.ndarray:
    """The grasped frame in the TCP frame for a side grasp of a cylinder of radius r.

    ``height_m`` does not change this transform (the grasped frame is at grasp height by
    definition); it is accepted so callers can pass a grasp's parameters uniformly.
    """
    if radius_m <= 0:
        raise ValueError(f"vessel radius must be positive, got {radius_m}")
    if 2 * radius_m > MAX_OPENING_M:
        raise ValueError(
            f"a vessel of radius {radius_m:.3f} m is wider than the gripper's {MAX_OPENING_M:.2f} m opening"
        )
    T = np.eye(4)
    T[:3, :3] = R_TCP_GRASPED
    T[:3, 3] = [0.0, 0.0, depth_m]
    return T


def side_grasp(radius_m: float, height_m: float, depth_m: float = 0.0) -> SideGrasp:
    """A side grasp of a cylinder of radius r, ``height_m`` above its bottom."""
    if height_m < 0:
        raise ValueError(f"grasp height must be non-negative, got {height_m}")
    T_bottom = np.eye(4)
    T_bottom[2, 3] = -height_m
    return SideGrasp(radius_m, height_m, T_tcp_grasped(radius_m, height_m, depth_m), T_bottom, 2 * radius_m)
