"""Pouring control: the paper's shaping-function controller and the PD baseline.

Public API::

    from chembt.control import make_controller, ScaleProfile, TiltVolumeModel
    ctrl = make_controller("shaping" | "pd", target_g, "ika" | "balance", model)
    cmd = ctrl.update(t, reading_value_g, reading_stamp, tilt_rad)  # -> PourCommand
    cmd.tilt_rate (rad/s), cmd.done, cmd.phase, cmd.predicted_g, cmd.reading_g

``make_controller("shaping", ..., law="granular")`` gives the shaping controller's mode for
powders (:class:`GranularPourController`: shaken bursts, so that the powder trickles with the tilt).
"""

from chembt.control.factory import make_controller
from chembt.control.geometry import TiltVolumeModel
from chembt.control.granular import GranularParams, GranularPourController
from chembt.control.pouring import (
    CONTROLLERS,
    PDParams,
    PDPourController,
    PourCommand,
    PourController,
    ScaleProfile,
    ShapingParams,
    ShapingPourController,
    shaping_function,
)

__all__ = [
    "CONTROLLERS",
    "GranularParams",
    "GranularPourController",
    "PDParams",
    "PDPourController",
    "PourCommand",
    "PourController",
    "ScaleProfile",
    "ShapingParams",
    "ShapingPourController",
    "TiltVolumeModel",
    "make_controller",
    "shaping_function",
]
