"""A pouring controller by name: the one place that knows every controller (so that the
controllers' modules need not import each other)."""

from __future__ import annotations

from dataclasses import replace

from chembt.control.geometry import TiltVolumeModel
from chembt.control.granular import GranularParams, GranularPourController
from chembt.control.pouring import (
    CONTROLLERS,
    PDParams,
    PDPourController,
    PourController,
    ScaleProfile,
    ShapingParams,
    ShapingPourController,
)


def make_controller(
    kind: str, target_g: float, scale: ScaleProfile | str = "ika", model: TiltVolumeModel | None = None, **params
) -> PourController:
    """A controller by name ("shaping" or "pd"); ``params`` override the tuning defaults."""
    if isinstance(scale, str):
        scale = ScaleProfile.for_device(scale)
    if kind == "shaping":
        if model is None:
            raise ValueError("the shaping controller needs the source vessel's TiltVolumeModel")
        law = params.pop("law", "liquid")
        if law == "granular":
            known = {k: v for k, v in params.items() if k in GranularParams.__dataclass_fields__}
            return GranularPourController(target_g, scale, model, replace(GranularParams(), **known))
        return ShapingPourController(target_g, scale, model, replace(ShapingParams(), **params), law=law)
    if kind == "pd":
        approach = params.pop("approach_tilt", None)
        if approach is None:
            approach = 0.0 if model is None else max(model.onset_tilt() - ShapingParams().approach_margin_rad, 0.0)
        return PDPourController(target_g, scale, replace(PDParams(), **params), approach_tilt=approach)
    raise ValueError(f"unknown pouring controller {kind!r} (expected one of {', '.join(CONTROLLERS)})")
