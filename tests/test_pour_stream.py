"""A large pour on a late scale streams on instead of bursting and waiting out each burst.

On the IKA's scale (1 g, 2-5 s late) every round of burst and settled reading costs the delay and the
settling; 50 g took four or five such rounds. Now the first burst's rise tells the law while it still
pours, and the tilt ramps on in a stream read through the predictor until it is a digit short. The bench
is tests/test_control.py's (its own weir flow and delayed, filtered, quantised, noisy scale), not the
simulator's; the controller is not told the delay.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_control import DelayedScalePour, run_pour  # tests/ is on sys.path (rootdir-relative test modules)

from chembt.control import ScaleProfile, ShapingPourController, TiltVolumeModel


def _pour(target: float, delay: float, seed: int):
    rng = np.random.default_rng(seed)
    bench = DelayedScalePour(
        rng, fill_ml=150.0 + rng.uniform(-4, 4), delay=delay, tau=0.4, flow_gain=rng.uniform(0.8, 1.2)
    )
    ctrl = ShapingPourController(target, ScaleProfile.for_device("ika"), TiltVolumeModel(0.035, 0.095, 150.0))
    commands = []
    poured, elapsed, cmd = run_pour(ctrl, bench, commands=commands)
    assert cmd.done, cmd
    return ctrl, poured, elapsed, commands


def test_fifty_grams_on_a_late_scale_stream_on_before_the_first_wait():
    """Before: the first burst (a static-capped peak held 3 s) was waited out at 14-18 g of 50 predicted, and
    50 g took 25-50 s on this bench (mean 37 s over these draws); now the first wait comes once the stream is
    near the target, and the pours take 18-30 s and land as the large pours of test_control must."""
    errors, times = [], []
    for delay in (2.0, 3.0):
        for seed in range(4):
            ctrl, poured, elapsed, commands = _pour(50.0, delay, seed)
            first_wait = next(c for c in commands if c.phase == "wait")
            assert first_wait.predicted_g >= 0.7 * 50.0, (delay, seed, first_wait)
            assert any(b.lobe_s > 1.5 and b.hold_s == 0.0 for b in ctrl.bursts), "no stream"
            errors.append(poured - 50.0)
            times.append(elapsed)
    assert np.mean(np.abs(errors)) <= 1.5 and max(np.abs(errors)) <= 2.5, errors
    assert np.mean(times) <= 30.0, times


@pytest.mark.parametrize("target", [10.0, 20.0, 30.0])
def test_smaller_pours_are_not_streamed(target):
    """A stream needs a rise of several digits while it pours and a target well above it (35 digits): 10-30 g
    are poured in bursts as before."""
    ctrl, poured, _, _ = _pour(target, 3.0, 1)
    assert not any(b.lobe_s > 1.5 and b.hold_s == 0.0 for b in ctrl.bursts)
    assert abs(poured - target) <= max(1.5, 0.05 * target), poured
