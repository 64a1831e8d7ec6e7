"""time_path's spline: written out to keep scipy out of chembt's start-up, it must be scipy's natural CubicSpline."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline  # the reference only

from chembt.motion.timing import NaturalCubicSpline


def test_the_natural_spline_is_scipys():
    rng = np.random.default_rng(1)
    for n in (2, 3, 7, 200):
        x = np.cumsum(rng.uniform(0.01, 1.0, n))
        y = rng.normal(size=(n, 7))
        ours, theirs = NaturalCubicSpline(x, y), CubicSpline(x, y, axis=0, bc_type="natural")
        xq = np.concatenate([np.linspace(x[0] - 0.1, x[-1] + 0.1, 500), x])
        for nu in range(4):
            expected = theirs(xq) if nu == 0 else theirs.derivative(nu)(xq)
            assert np.allclose(ours(xq, nu), expected, rtol=1e-10, atol=1e-10)


def test_bad_knots_are_refused():
    with pytest.raises(ValueError, match="increasing"):
        NaturalCubicSpline([0.0, 0.0, 1.0], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="derivative order 4"):
        NaturalCubicSpline([0.0, 1.0, 2.0], np.zeros((3, 2)))(np.array([0.5]), 4)
