"""chembt.chemistry against facts.md's solubility table, on both bases."""

import pytest

from chembt.chemistry import (
    ALUM_HYDRATE_FACTOR,
    hydrate_per_free_water,
    saturation_mass_g,
    solubility_g_per_100g,
    substance,
)
from chembt.errors import InputError

FACTS = {
    "nacl": {0: 35.67, 20: 35.94, 40: 36.46, 60: 37.16, 80: 38.18, 100: 39.12},
    "sucrose": {0: 179.2, 20: 203.9, 40: 238.1, 60: 287.3, 80: 362.1, 100: 487.2},
}
ALUM_ANHYDROUS = {0: 2.96, 20: 6.01, 40: 13.6, 60: 33.3, 80: 72.0}
ALUM_HYDRATE = {0: 5.58, 20: 11.63, 40: 28.2, 60: 84.8, 80: 333.0}  # facts.md's hydrate column


@pytest.mark.parametrize("name", ["nacl", "sucrose"])
def test_tabulated_values_are_reproduced(name):
    for t, value in FACTS[name].items():
        assert solubility_g_per_100g(name, t) == pytest.approx(value, rel=1e-9)
        assert solubility_g_per_100g(name, t, "anhydrous") == pytest.approx(value, rel=1e-9)


def test_alum_bases_are_kept_apart_and_hydrate_column_follows_from_anhydrous():
    for t, value in ALUM_ANHYDROUS.items():
        assert solubility_g_per_100g("alum", t, "anhydrous") == pytest.approx(value, rel=1e-9)
    for t, value in ALUM_HYDRATE.items():
        assert solubility_g_per_100g("potassium alum", t, "handled") == pytest.approx(value, rel=0.005)
    # the paper's 11.4 g/100 g at room temperature is on the hydrate basis, not 6
    assert 10.5 < solubility_g_per_100g("alum", 19.0) < 11.7


def test_hydrate_conversion_conserves_salt_and_water():
    S = 13.6
    H = hydrate_per_free_water(S, ALUM_HYDRATE_FACTOR)
    anhydrous = H / ALUM_HYDRATE_FACTOR
    water = 100.0 + H - anhydrous
    assert 100.0 * anhydrous / water == pytest.approx(S)


def test_interpolation_is_monotonic_and_between_neighbours():
    for name in ("nacl", "sucrose", "alum"):
        values = [solubility_g_per_100g(name, t) for t in range(0, 81, 5)]
        assert all(b > a for a, b in zip(values, values[1:]))
    assert 203.9 < solubility_g_per_100g("sucrose", 30) < 238.1
    assert solubility_g_per_100g("sucrose", 30) == pytest.approx(219.5, rel=0.01)  # handbook value at 30 °C


def test_saturation_mass_scales_with_water():
    assert saturation_mass_g("NaCl", 50.0, 20.0) == pytest.approx(0.5 * 35.94)


def test_bad_names_and_temperatures_are_clear_errors():
    with pytest.raises(InputError, match="unknown substance 'unobtainium'"):
        substance("unobtainium")
    with pytest.raises(InputError, match="tabulated from 0 to 100"):
        solubility_g_per_100g("nacl", 120.0)
    with pytest.raises(InputError, match="not a solute"):
        solubility_g_per_100g("water", 20.0)
    with pytest.raises(ValueError):
        solubility_g_per_100g("nacl", 20.0, basis="molar")


def test_aliases_and_granular_properties():
    assert substance("Sodium Chloride").name == "nacl"
    for name in ("nacl", "sucrose", "alum"):
        s = substance(name)
        assert s.phase == "solid" and 0.5 < s.bulk_density_g_per_ml < s.density_g_per_ml
        assert 25 < s.angle_of_repose_deg < 45
