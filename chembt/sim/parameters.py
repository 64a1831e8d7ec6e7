"""Per-seed randomisation of the simulated lab's physical parameters.

A controller tuned on one simulated bench must work on the next real one, so every run
draws its physics from plausible ranges (the issue's list and facts.md): flow coefficients
+-25 %, lip geometry, angle of repose +-5 degrees, initial fill, vessel poses up to 3 cm
from the layout's nominal ones, lighting, scale delays and noise, thermal coupling, how a
shaken powder creeps. The
whole draw is a plain dict (``SimBackend.parameters``) for the run record.
"""

from __future__ import annotations

import math

import numpy as np

from chembt.chemistry import SUBSTANCES

# nominal values and the relative / absolute spreads drawn around them
WEIR_CD = 0.61  # facts.md: 0.60-0.62
BEVERLOO_C = 0.58  # facts.md
BEVERLOO_K = 1.5  # facts.md
FLOW_SPREAD = 0.25
REPOSE_SPREAD_DEG = 5.0
POSE_OFFSET_M = 0.03  # vessels on the table
POSE_OFFSET_ON_DEVICE_M = 0.012  # a vessel on a device's top plate stays on it
YAW_SPREAD_DEG = 8.0
FILL_SPREAD = 0.03  # liquids +-3 %, solids +-2 %
SOLID_FILL_SPREAD = 0.02


def draw_parameters(lab, seed: int) -> dict:
    """Every randomised parameter for ``lab`` under ``seed`` (deterministic)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 5]))

    def spread(nominal: float, rel: float) -> float:
        return float(nominal * rng.uniform(1.0 - rel, 1.0 + rel))

    params: dict = {"seed": int(seed)}
    params["flow"] = {
        "weir_cd": spread(WEIR_CD, FLOW_SPREAD),
        "beverloo_c": spread(BEVERLOO_C, FLOW_SPREAD),
        "beverloo_k": spread(BEVERLOO_K, 0.1),
    }
    params["repose_deg"] = {
        name: float(s.angle_of_repose_deg + rng.uniform(-REPOSE_SPREAD_DEG, REPOSE_SPREAD_DEG))
        for name, s in SUBSTANCES.items()
        if s.angle_of_repose_deg is not None
    }
    params["avalanche_drop_deg"] = float(rng.uniform(2.0, 5.0))
    params["dissolution"] = {"rate_scale": spread(1.0, 0.25), "crystallisation_scale": spread(1.0, 0.25)}
    params["lips"] = {
        vid: {
            "spout_width_m": float(
                rng.uniform(0.008, 0.016) if v.kind in ("beaker", "flask") else rng.uniform(0.004, 0.008)
            ),
            "spout_depth_m": float(rng.uniform(0.0005, 0.003) if v.kind == "beaker" else rng.uniform(0.0, 0.0005)),
            "wetting_head_m": float(rng.uniform(0.0005, 0.002)),
        }
        for vid, v in lab.vessels.items()
    }
    params["fill"] = {}
    for vid, v in lab.vessels.items():
        fill = {}
        for name, ml in v.contents.liquids.items():
            fill[name] = float(ml * rng.uniform(1 - FILL_SPREAD, 1 + FILL_SPREAD))
        for name, g in v.contents.solids.items():
            fill[name] = float(g * rng.uniform(1 - SOLID_FILL_SPREAD, 1 + SOLID_FILL_SPREAD))
        params["fill"][vid] = fill
    params["poses"] = _draw_poses(lab, rng)
    params["lighting"] = {
        "direction": [float(x) for x in _light_direction(rng)],
        "diffuse": float(rng.uniform(0.55, 0.8)),
        "ambient": float(rng.uniform(0.45, 0.65)),
        "specular": float(rng.uniform(0.02, 0.1)),
        "flicker": float(rng.uniform(0.01, 0.04)),
        "noise_dn": float(rng.uniform(1.0, 3.0)),
    }
    params["ika_scale"] = {
        "delay_s": float(rng.uniform(2.6, 3.4)),
        "filter_s": float(rng.uniform(0.3, 0.8)),
        # sensor noise before the scale's filter (about a tenth of it shows after it)
        "noise_g": float(rng.uniform(0.5, 1.5)),
        "stir_noise_g_per_krpm": float(rng.uniform(2.0, 6.0)),
    }
    params["balance"] = {
        "delay_s": float(rng.uniform(0.05, 0.2)),
        "settle_s": float(rng.uniform(0.8, 1.2)),
        "noise_g": float(rng.uniform(0.002, 0.005)),
    }
    params["thermal"] = {
        "ambient_c": float(rng.uniform(20.0, 23.0)),
        "plate_ramp_c_per_s": float(rng.uniform(0.4, 0.6)),
        "plate_to_medium_w_per_k": spread(1.2, 0.25),
        "medium_loss_w_per_k": spread(0.25, 0.25),
        "probe_offset_c": float(rng.uniform(-0.3, 0.3)),
    }
    # drawn last, so that adding it left every earlier draw of a seed as it was
    params["agitation"] = {
        "agitation_scale": float(rng.uniform(0.1, 0.2)),
        "creep_s": float(rng.uniform(0.1, 0.3)),
        "agitation_threshold": float(rng.uniform(0.02, 0.05)),
    }
    return params


def _light_direction(rng) -> np.ndarray:
    """A light from above the bench, within about 35 degrees of the zenith."""
    polar = math.radians(rng.uniform(5.0, 35.0))
    azimuth = rng.uniform(0.0, 2 * math.pi)
    return np.array([math.sin(polar) * math.cos(azimuth), math.sin(polar) * math.sin(azimuth), math.cos(polar)])


def _draw_poses(lab, rng) -> dict:
    """Offsets (dx, dy, dyaw) of each vessel from its nominal pose, with no two vessels overlapping."""
    offsets: dict = {}
    placed: list[tuple[np.ndarray, float]] = []
    for vid, v in lab.vessels.items():
        limit = POSE_OFFSET_M if v.support == "table" else POSE_OFFSET_ON_DEVICE_M
        for _ in range(200):
            r = limit * math.sqrt(rng.uniform())
            a = rng.uniform(0, 2 * math.pi)
            d = np.array([r * math.cos(a), r * math.sin(a)])
            centre = v.pose[:2, 3] + d
            if all(np.linalg.norm(centre - c) > v.radius_m + rv + 0.01 for c, rv in placed):
                break
        else:
            d = np.zeros(2)
            centre = v.pose[:2, 3]
        placed.append((centre, v.radius_m))
        offsets[vid] = {
            "dx_m": float(d[0]),
            "dy_m": float(d[1]),
            "dyaw_rad": float(math.radians(rng.uniform(-YAW_SPREAD_DEG, YAW_SPREAD_DEG))),
        }
    return offsets
