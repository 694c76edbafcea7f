"""The radial ore/coke ratio of a charge (paper Figs. 12d, 13b, 13d)."""

import numpy as np
import pytest

from burden.model import BurdenChain, Scene
from burden.model.descent import flat_bed
from burden.model.errors import InvalidInput
from burden.model.ratio import charge_ratio, layer_thickness, ore_fraction, ore_to_coke, top_charge_ratio
from tests.paper import CONFIG, FURNACE


def level_charge(coke_top, ore_top, base=None, cells=30, order=("coke", "ore")):
    """Level layers: the bed's floor at ``base``, then two layers whose tops are at the given depths."""
    base = coke_top + 0.3 if base is None else base
    bed = flat_bed(FURNACE, base, cells)
    for kind, top in zip(order, (coke_top, ore_top)):
        bed = bed.with_layer(np.full(cells + 1, float(FURNACE.volume_above(top))), kind, kind)
    return bed


def test_ore_fraction_by_hand():
    # the ore fraction t_o/(t_o + t_c)
    assert ore_fraction(np.array([0.3, 0.0, 0.5]), np.array([0.1, 0.4, 0.0])) == pytest.approx([0.75, 0.0, 1.0])
    assert np.isnan(ore_fraction(0.0, 0.0))


def test_ore_to_coke_by_hand_and_null_below_the_minimum_coke():
    ratio = ore_to_coke(np.array([0.6, 0.6, 0.6]), np.array([0.3, 0.0099, 0.0]), 0.01)
    assert ratio[0] == pytest.approx(2.0)
    assert np.isnan(ratio[1:]).all()


def test_level_layers_in_the_throat_have_constant_thickness():
    bed = level_charge(coke_top=1.0, ore_top=0.6)
    r = charge_ratio(FURNACE, bed, -1, -2, 0.01)
    assert r.coke_thickness == pytest.approx(np.full(31, 0.3), abs=1e-12)
    assert r.ore_thickness == pytest.approx(np.full(31, 0.4), abs=1e-12)
    assert r.ore_fraction == pytest.approx(np.full(31, 4 / 7))
    assert r.ore_to_coke == pytest.approx(np.full(31, 4 / 3))
    assert r.r_over_R[-1] == pytest.approx(1.0) and r.radius[-1] == pytest.approx(FURNACE.throat_radius)


def test_level_layers_in_the_stack_are_read_vertically():
    bed = level_charge(coke_top=3.0, ore_top=2.5, base=3.2)
    r = charge_ratio(FURNACE, bed, -1, -2, 0.01)
    assert r.ore_thickness == pytest.approx(np.full(31, 0.5), abs=1e-12)
    assert r.coke_thickness == pytest.approx(np.full(31, 0.2), abs=1e-12)
    # the charge's top surface at 2.5 m sets the radii, out to the wall there
    assert r.radius[-1] == pytest.approx(FURNACE.wall_radius(2.5))
    assert r.fractional_radius == pytest.approx(np.linspace(0, 1, 31))


def test_layer_thickness_of_a_sloping_layer():
    cells = 50
    rho = np.linspace(0, 1, cells + 1)
    bed = flat_bed(FURNACE, 1.2, cells)
    top = 1.2 - 0.2 * rho  # in the throat r = rho R: the top rises 0.2 m from the axis to the wall
    bed = bed.with_layer(FURNACE.volume_above(top), "ore", "ore")
    assert layer_thickness(FURNACE, bed, 0, np.array([0.0, 1.5, 3.0])) == pytest.approx([0.0, 0.1, 0.2])


def test_the_ratio_is_only_given_for_ore_lying_on_coke():
    assert top_charge_ratio(FURNACE, level_charge(1.0, 0.6, order=("ore", "coke")), "ore", 0.01) is None
    assert top_charge_ratio(FURNACE, flat_bed(FURNACE, 1.4, 10), "ore", 0.01) is None


@pytest.mark.parametrize("order, ore, coke", [(("coke", "ore"), 0.4, 0.3), (("ore", "coke"), 0.3, 0.4)])
def test_the_top_charge_reads_each_layer_as_its_own_kind(order, ore, coke):
    # floor 1.3 m, first layer 1.3-1.0 m (0.3 m), second 1.0-0.6 m (0.4 m): the kind charged last is on top
    r = top_charge_ratio(FURNACE, level_charge(1.0, 0.6, order=order), order[-1], 0.01)
    assert r.ore_thickness == pytest.approx(np.full(31, ore), abs=1e-12)
    assert r.coke_thickness == pytest.approx(np.full(31, coke), abs=1e-12)


def test_a_ratio_needs_one_ore_and_one_coke_layer():
    bed = level_charge(1.0, 0.6)
    for layers in ((-1, -1), (-2, -1), (0, 5)):
        with pytest.raises(InvalidInput):
            charge_ratio(FURNACE, bed, *layers, 0.01)
    with pytest.raises(InvalidInput, match="min_coke"):
        charge_ratio(FURNACE, bed, -1, -2, 0.0)


def charge_profile(stock_line, cells):
    chain = BurdenChain(CONFIG, Scene.build(outputs=("ratio_profile",), numerics={"grid_cells": cells}))
    return chain.run(stock_line).ratio_profile


@pytest.mark.parametrize("stock_line", [1.4, 3.0])
def test_the_ratio_profile_converges_as_the_grid_refines(stock_line):
    rho = np.linspace(0.0, 1.0, 201)

    def on_common_grid(cells):
        r = charge_profile(stock_line, cells)
        return np.interp(rho, r.fractional_radius, r.ore_fraction)

    reference = on_common_grid(960)
    errors = [np.mean(np.abs(on_common_grid(cells) - reference)) for cells in (30, 60, 120)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < errors[0] / 4
    assert errors[2] < 1e-3
