"""Initial velocity (Eqs. 5-7), attenuation (Eqs. 9-11) and the ore blend (Sect. 3.4)."""

import math

import pytest

from burden.model import default_furnace
from burden.model.errors import InvalidInput
from burden.model.materials import attenuation_coefficient, blend, initial_velocity, is_extrapolated

FEEDER = (math.radians(45.0), 0.6)  # throttle 45 deg, pipe 600 mm (assumptions: the paper gives neither)


@pytest.fixture(scope="module")
def materials():
    return default_furnace().materials


@pytest.mark.parametrize("name, expected", [
    ("pellet", 1.195 + 0.0108 * 45 + 8.94e-4 * 600),   # Eq. 5: 2.2174 m/s
    ("sinter", 1.35 + 0.00785 * 45 + 6.94e-4 * 600),   # Eq. 6: 2.11965 m/s
    ("coke", 1.445 + 0.0103 * 45 + 7.3e-4 * 600),      # Eq. 7: 2.3465 m/s
])
def test_initial_velocity_eqs_5_to_7(materials, name, expected):
    assert initial_velocity(materials[name], *FEEDER) == pytest.approx(expected, rel=1e-12)


def test_initial_velocity_eq_6_by_hand(materials):
    assert initial_velocity(materials["sinter"], *FEEDER) == pytest.approx(2.11965, rel=1e-12)


@pytest.mark.parametrize("name, expected", [
    ("pellet", 0.965 - 0.0095 * 30),   # Eq. 9: 0.68
    ("sinter", 0.968 - 0.0125 * 30),   # Eq. 10: 0.593
    ("coke", 0.966 - 0.0118 * 30),     # Eq. 11: 0.612
])
def test_attenuation_eqs_9_to_11_at_30_deg(materials, name, expected):
    assert attenuation_coefficient(materials[name], math.radians(30)) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("name, table", [
    ("pellet", [0.79, 0.72, 0.67, 0.62, 0.58, 0.55]),   # Table 3
    ("sinter", [0.74, 0.65, 0.58, 0.52, 0.46, 0.43]),   # Table 4
    ("coke", [0.75, 0.67, 0.60, 0.53, 0.49, 0.46]),     # Table 5
])
def test_attenuation_fits_stay_near_the_dem_points(materials, name, table):
    # the paper's own fits miss its DEM points by up to 0.025 (coke at 45 deg: 0.966 - 0.0118 * 45 = 0.435)
    for angle, k_dem in zip(range(20, 50, 5), table):
        assert attenuation_coefficient(materials[name], math.radians(angle)) == pytest.approx(k_dem, abs=0.03)


def test_ore_blend_is_the_mass_weighted_mean_of_sinter_and_pellet(materials):
    # Sect. 3.4: 75 % sinter, 20 % pellet, lump ignored: weights 0.75/0.95 and 0.20/0.95
    ore = materials["ore"]
    k = attenuation_coefficient(ore, math.radians(30))
    assert k == pytest.approx((0.75 * 0.593 + 0.20 * 0.68) / 0.95, rel=1e-12)
    v0 = initial_velocity(ore, *FEEDER)
    assert v0 == pytest.approx((0.75 * 2.11965 + 0.20 * 2.2174) / 0.95, rel=1e-12)
    assert ore.friction == 0.52  # the paper's sinter value (Sect. 3.4)


def test_extrapolation_outside_20_to_45_deg_is_flagged(materials):
    sinter = materials["sinter"]
    assert not is_extrapolated(sinter, math.radians(20))
    assert not is_extrapolated(sinter, math.radians(45))
    assert is_extrapolated(sinter, math.radians(19.9))
    assert is_extrapolated(sinter, math.radians(50))


def test_blend_refuses_mixing_ore_and_coke(materials):
    with pytest.raises(InvalidInput, match="cannot mix ore and coke"):
        blend("mix", {materials["sinter"]: 1.0, materials["coke"]: 1.0}, friction=0.5,
              bulk_density=1000.0, repose=materials["sinter"].repose)
