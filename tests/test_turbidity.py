"""Turbidity on synthetic images drawn with OpenCV: a dish, turbid or clear, bubbles, lighting noise."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from chembt.errors import InputError
from chembt.perception.turbidity import Circle, DissolutionMonitor, detect_dish, measure_turbidity, square_around


def dish_image(rng, turbid: float, centre=(330, 250), radius=120, bubbles=0, light=1.0, noise=4.0):
    """A dark hotplate top, a glass dish rim, contents from clear (0) to milky (1)."""
    h, w = 480, 640
    yy, xx = np.mgrid[0:h, 0:w]
    gradient = 40 + 25 * (xx / w) + 10 * (yy / h)  # uneven lighting
    image = np.stack([gradient * 0.9, gradient, gradient * 1.1], axis=-1)
    clear = np.array([55, 60, 66], dtype=float)
    milky = np.array([225, 225, 220], dtype=float)
    contents = (1 - turbid) * clear + turbid * milky
    mask = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 <= (radius - 4) ** 2
    image[mask] = contents
    image = np.clip(image * light + rng.normal(0, noise, image.shape), 0, 255).astype(np.uint8)
    cv2.circle(image, centre, radius, (200, 200, 205), 3)  # the glass rim
    for _ in range(bubbles):
        a = rng.uniform(0, 2 * np.pi)
        r = rng.uniform(0, radius - 15)
        c = (int(centre[0] + r * np.cos(a)), int(centre[1] + r * np.sin(a)))
        cv2.circle(image, c, int(rng.integers(2, 6)), (245, 245, 245), -1)
    return np.ascontiguousarray(image)


def test_detects_the_dish_as_the_largest_circle():
    rng = np.random.default_rng(0)
    for turbid in (0.0, 0.5, 1.0):
        image = dish_image(rng, turbid, centre=(300, 260), radius=110, bubbles=10)
        circle = detect_dish(image)
        assert circle is not None
        assert abs(circle.x - 300) < 5 and abs(circle.y - 260) < 5
        assert abs(circle.radius - 110) < 8


def test_turbid_contents_read_brighter_than_clear_ones_despite_bubbles_and_light():
    rng = np.random.default_rng(1)
    values = []
    for turbid in (1.0, 0.6, 0.3, 0.0):
        m = measure_turbidity(dish_image(rng, turbid, bubbles=15, light=rng.uniform(0.9, 1.1)))
        values.append(m.value)
        x0, y0, x1, y1 = m.roi
        assert (x1 - x0) == pytest.approx(2 * m.circle.radius, abs=4)
        assert m.inner_value >= m.value * 0.8 or turbid == 0.0
    assert values == sorted(values, reverse=True)
    assert values[0] - values[-1] > 40


def test_clear_solution_stays_put_under_noise():
    rng = np.random.default_rng(2)
    a = measure_turbidity(dish_image(rng, 0.0, bubbles=5)).value
    b = measure_turbidity(dish_image(rng, 0.0, bubbles=5, light=1.01)).value
    assert abs(a - b) / a < 0.02


def test_no_dish_is_a_clear_error():
    rng = np.random.default_rng(3)
    flat = np.clip(rng.normal(60, 2, (480, 640, 3)), 0, 255).astype(np.uint8)
    assert detect_dish(flat) is None
    with pytest.raises(InputError, match="no dish found"):
        measure_turbidity(flat)
    with pytest.raises(InputError, match="RGB uint8"):
        measure_turbidity(np.zeros((10, 10)))
    with pytest.raises(InputError, match="outside"):
        square_around(Circle(-500, -500, 10), (480, 640, 3))


def test_monitor_says_dissolved_when_successive_observations_stop_changing():
    monitor = DissolutionMonitor(threshold=0.02)
    assert not monitor.observe(180.0)  # first observation: nothing to compare with
    assert not monitor.observe(140.0)
    assert not monitor.observe(90.0)
    assert monitor.observe(89.0)
    assert monitor.relative_change == pytest.approx(1.0 / 90.0)
    with pytest.raises(InputError):
        monitor.observe(float("nan"))
