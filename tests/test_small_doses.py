"""Small water doses (1-5 g) on the IKA's 1 g scale, 2-5 s late: a solubility search's last steps.

The bench is tests/test_control.py's (weir flow out of a tilted cylinder, a meniscus that holds until its
head is 0.5-2 mm and then lets go, a flow gain the controller is not told, a late, filtered, noisy 1 g
scale). Asked 3-5 g, the controller used to hold a burst past the meniscus before the flow gain was told
and pour 3-8 g too much; a solubility search adds water, so overshoot is the costly side.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_control import DelayedScalePour, run_pour  # tests/ is on sys.path (rootdir-relative test modules)

from chembt.control import ScaleProfile, ShapingPourController, TiltVolumeModel


def small_dose(target: float, trial: int):
    """One seeded pour of ``target`` g: (poured g, elapsed s, the controller)."""
    rng = np.random.default_rng(int(1000 * target) + trial)
    bench = DelayedScalePour(
        rng,
        fill_ml=130.0 + rng.uniform(-3, 3),
        flow_gain=rng.uniform(0.5, 2.0),
        wetting_head=rng.uniform(0.0005, 0.002),
        delay=rng.uniform(2.0, 5.0),
    )
    ctrl = ShapingPourController(target, ScaleProfile.for_device("ika"), TiltVolumeModel(0.035, 0.095, 130.0))
    poured, elapsed, cmd = run_pour(ctrl, bench, limit=200.0)
    assert cmd.done, cmd
    return poured, elapsed, ctrl


@pytest.mark.parametrize("target", [2.0, 3.0, 4.0, 5.0])
def test_a_small_dose_on_the_coarse_late_scale_lands_within_a_digit_and_short_rather_than_over(target):
    errors = [small_dose(target, trial)[0] - target for trial in range(4)]
    # the old controller, on these draws: 3 g +3.4, +6.2; 4 g +3.9, +4.5; 5 g +1.2
    assert max(errors) <= 0.9, errors
    assert np.mean(errors) <= 0.25, errors  # aimed short: a settled reading is its digit +- half a digit


def test_a_rise_of_a_digit_or_two_does_not_set_the_scales_delay():
    """Over a rise of a gram or two every delay fits about as well (the simulator's 2.6 s scale was fitted 1.0 s,
    and each later reading was taken as settled before its burst had shown): a 2 g pour leaves the delay to the
    rises' bounds, and still lands."""
    poured, _, ctrl = small_dose(2.0, 0)
    assert ctrl.delay.estimates == [] and not ctrl.delay.known
    assert abs(poured - 2.0) <= 0.9, poured
