"""Furnace and chute geometry (docs/model.md, "Coordinates and furnace geometry" and "Chute geometry") against
hand-computed values."""

import math

import numpy as np
import pytest

from burden.model.errors import InvalidInput
from burden.model.furnace import Chute, Furnace, effective_length, tip_position

COT_83 = 0.1227845609029046  # 1/tan(83 deg)


def test_wall_radius_is_the_throat_radius_down_to_the_throat_height():
    furnace = Furnace()
    assert furnace.throat_height == 1.7
    assert furnace.wall_radius(-1.0) == 3.0
    assert furnace.wall_radius(1.4) == 3.0  # the specified stock line lies inside the throat
    assert furnace.wall_radius(1.7) == 3.0


def test_wall_radius_widens_at_the_stack_angle():
    # r_w = R + (z - H_h)/tan(beta_s) = 3 + 1.0 * 0.12278456 at z = 2.7 m
    assert Furnace().wall_radius(2.7) == pytest.approx(3.0 + COT_83, rel=1e-12)


def test_depth_of_wall_radius_inverts_wall_radius():
    furnace = Furnace()
    z = np.array([1.7, 2.0, 7.5, 14.0])
    assert furnace.depth_of_wall_radius(furnace.wall_radius(z)) == pytest.approx(z, rel=1e-12)


def test_volume_above_a_stack_depth_by_hand():
    # W(2.7) = pi R^2 H_h + pi (R^2 x + R c x^2 + c^2 x^3 / 3) with H_h = 1.7, x = 1, c = cot 83 deg
    assert Furnace().volume_above(2.7) == pytest.approx(77.51370630671455, rel=1e-12)


@pytest.mark.parametrize("depth", [-2.0, 0.0, 0.7, 1.4, 1.7, 1.7000001, 3.0, 9.0, 14.0])
def test_depth_of_volume_inverts_volume_above(depth):
    furnace = Furnace()
    assert furnace.depth_of_volume(furnace.volume_above(depth)) == pytest.approx(depth, abs=1e-9)


@pytest.mark.parametrize("stack_angle_deg", [75.0, 83.0, 89.99, 90.0])
def test_depth_of_volume_keeps_its_digits_up_to_a_vertical_stack(stack_angle_deg):
    # at 90 deg 1/tan is 6e-17, not 0: (cbrt(R^3 + 3 c W/pi) - R)/c lost every digit (14 m came back as 1.7 m)
    furnace = Furnace(stack_angle=np.radians(stack_angle_deg))
    depth = np.linspace(-2.0, furnace.bottom_depth, 2001)
    assert np.max(np.abs(furnace.depth_of_volume(furnace.volume_above(depth)) - depth)) < 1e-13


def test_effective_length_at_30_deg():
    # l_beta = l - e/tan(alpha) = 2.6 - 0.8/tan(30 deg), the reading that reproduces Table 7
    assert effective_length(Chute(), math.radians(30)) == pytest.approx(1.214359353944898, rel=1e-12)


def test_effective_length_changes_sign_at_atan_e_over_l():
    contact = Chute().contact_angle
    assert math.degrees(contact) == pytest.approx(17.102728969052375, rel=1e-12)
    assert effective_length(Chute(), contact - 1e-6) < 0 < effective_length(Chute(), contact + 1e-6)


def test_tip_position_at_30_deg():
    # r = l_beta sin(alpha); z = -(l + h2) + l cos(alpha) + e sin(alpha)
    radius, depth = tip_position(Chute(), math.radians(30))
    assert radius == pytest.approx(0.6071796769724489, rel=1e-12)
    assert depth == pytest.approx(-0.19833395016045946, rel=1e-12)


def test_a_vertical_chute_tip_hangs_h2_above_the_zero_stock_line():
    radius, depth = tip_position(Chute(), 0.0)
    assert radius == 0.0
    assert depth == pytest.approx(-0.25)


def test_rotation_speed_default_is_8_rpm_in_rad_per_s():
    assert Chute().rotation_speed == pytest.approx(2 * math.pi * 8 / 60)


@pytest.mark.parametrize("field, kwargs", [
    ("throat_radius", {"throat_radius": -1.0}),
    ("stack_angle", {"stack_angle": 0.0}),
    ("stock_rod_radius", {"stock_rod_radius": 3.5}),
    ("chute.length", {"chute": Chute(length=3.5)}),
])
def test_impossible_furnaces_are_refused_naming_the_field(field, kwargs):
    with pytest.raises(InvalidInput) as caught:
        Furnace(**kwargs)
    assert caught.value.field == field
