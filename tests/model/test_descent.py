"""The burden descending model and the layer bed (paper Sect. 2.1.3)."""

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from burden.model.descent import (
    BurdenBed,
    descend,
    descend_for_charge,
    descend_to_stock_line,
    flat_bed,
    layer_structure,
    total_volume,
    trim,
)
from burden.model.errors import InvalidInput
from burden.model.profile import grid_nodes, lay_heap, volume_between
from tests.paper import CONFIG, FURNACE

R, C = FURNACE.throat_radius, FURNACE.wall_slope


def layered_bed(cells=60, charges=3, stock_line=2.0, seed=0):
    """A bed of alternating coke and ore layers laid as heaps, so no boundary is level."""
    rng = np.random.default_rng(seed)
    bed = flat_bed(FURNACE, stock_line, cells)
    for i in range(2 * charges):
        kind = ("coke", "ore")[i % 2]
        bed = descend_to_stock_line(bed, FURNACE, stock_line)[0]
        top, depth = bed.top, FURNACE.depth_of_volume(bed.top)
        for _ in range(4):
            heap = lay_heap(FURNACE, top, depth, rng.uniform(2, 6), rng.uniform(0.5, 2.8), np.radians(30),
                            np.radians(33))
            top, depth = heap.volume_coordinate, heap.depth
        bed = bed.with_layer(top, kind, kind)
    return bed


def test_a_flat_bed_is_level_from_the_axis_to_the_wall():
    surface = flat_bed(FURNACE, 3.0, 40).surface(FURNACE)
    assert surface.depth == pytest.approx(np.full(41, 3.0), abs=1e-12)
    assert surface.radius[0] == 0 and surface.radius[-1] == pytest.approx(FURNACE.wall_radius(3.0))
    assert np.all(np.diff(surface.radius) > 0)


def test_descent_in_the_throat_moves_straight_down_by_volume_over_area():
    bed = flat_bed(FURNACE, 0.5, 20)
    moved = descend(bed, np.pi * R**2 * 0.6)
    assert moved.surface(FURNACE).depth == pytest.approx(np.full(21, 1.1), abs=1e-12)
    assert moved.surface(FURNACE).radius == pytest.approx(bed.surface(FURNACE).radius, abs=1e-12)


def test_descent_into_the_stack_keeps_the_fractional_radius():
    # a level boundary at H_h = 1.7 m descends by the frustum volume to 3.0 m: (pi/3c)((R + 1.3c)^3 - R^3)
    bed = flat_bed(FURNACE, 1.7, 20)
    moved = descend(bed, np.pi / (3 * C) * ((R + 1.3 * C) ** 3 - R**3))
    surface = moved.surface(FURNACE)
    assert surface.depth == pytest.approx(np.full(21, 3.0), abs=1e-12)
    assert surface.radius / FURNACE.wall_radius(3.0) == pytest.approx(grid_nodes(20), abs=1e-14)


@pytest.mark.parametrize("volume", [0.0, 1e-6, 3.7, 36.6, 400.0])
def test_descent_conserves_the_volume_between_every_pair_of_boundaries(volume):
    bed = layered_bed()
    moved = descend(bed, volume)
    assert moved.layer_volumes() == pytest.approx(bed.layer_volumes(), rel=1e-12, abs=1e-9)
    b0, b1 = bed.boundaries, moved.boundaries
    assert volume_between(b1[0], b1[-1], bed.cells) == pytest.approx(volume_between(b0[0], b0[-1], bed.cells))


def test_descent_conserves_physical_volume_measured_in_r_and_z():
    """The volume coordinate's claim checked in physical space: integrate 2 pi r (z_lower - z_upper) dr."""
    bed = layered_bed(cells=400, charges=1, stock_line=1.2)
    moved = descend(bed, 55.0)

    def physical_volume(b, layer):
        s = layer_structure(b, FURNACE, CONFIG.memory_depth)
        (r_low, z_low), (r_up, z_up) = (s.radius[layer], s.depth[layer]), (s.radius[layer + 1], s.depth[layer + 1])
        r = np.linspace(0.0, r_low[-1], 40001)
        # beyond the upper boundary's end at the wall, the layer's top is the widening wall itself
        top = np.where(r <= r_up[-1], np.interp(r, r_up, z_up), FURNACE.depth_of_wall_radius(r))
        return np.trapezoid(2 * np.pi * r * np.maximum(np.interp(r, r_low, z_low) - top, 0.0), r)

    for layer in range(2):
        before, after = physical_volume(bed, layer), physical_volume(moved, layer)
        assert before == pytest.approx(bed.layer_volumes()[layer], rel=1e-5)
        assert after == pytest.approx(before, rel=1e-5)


def test_a_descent_of_zero_changes_nothing():
    bed = layered_bed()
    assert descend(bed, 0.0) is bed
    settled = descend_to_stock_line(bed, FURNACE, 2.0)[0]
    again, record = descend_to_stock_line(settled, FURNACE, 2.0)
    assert record.volume == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(again.tops, settled.tops, rtol=0, atol=1e-9)


def test_descent_to_the_stock_line_puts_the_surface_at_the_stock_rod_there():
    bed = layered_bed(stock_line=1.4)
    for stock_line in (2.0, 3.0, 4.5):
        moved, record = descend_to_stock_line(bed, FURNACE, stock_line)
        assert moved.surface(FURNACE).depth_at(FURNACE.stock_rod_radius) == pytest.approx(stock_line, abs=1e-3)
        assert record.volume > 0 and record.shortfall == 0
        assert record.surface_depth == pytest.approx(bed.surface(FURNACE).depth_at(FURNACE.stock_rod_radius))


def test_a_surface_below_the_stock_line_does_not_rise():
    bed = flat_bed(FURNACE, 3.0, 30)
    same, record = descend_to_stock_line(bed, FURNACE, 2.4)
    assert same is bed
    assert record.volume == 0 and record.shortfall == pytest.approx(0.6)


@pytest.mark.parametrize("stock_line", [1.0, 2.0, 3.0, 4.5])
def test_the_charge_descent_is_the_descent_with_the_new_surface_depth(stock_line):
    bed = layered_bed(stock_line=2.0)
    moved, record = descend_to_stock_line(bed, FURNACE, stock_line)
    again, same, depth = descend_for_charge(bed, FURNACE, stock_line)
    assert np.array_equal(again.tops, moved.tops) and np.array_equal(again.base, moved.base)
    assert same == record
    assert np.array_equal(depth, FURNACE.depth_of_volume(moved.top))  # bit for bit: one evaluation for two


def test_derived_beds_are_read_only_and_keep_their_own_dropped_volumes():
    bed = descend(layered_bed(charges=4), 120.0)
    trimmed = trim(bed, FURNACE, CONFIG.memory_depth)
    for derived in (bed, trimmed, trimmed.with_layer(trimmed.top, "coke", "coke")):
        assert not derived.base.flags.writeable and not derived.tops.flags.writeable
    assert trimmed.dropped_volume is not bed.dropped_volume
    assert descend(trimmed, 1.0).dropped_volume is not trimmed.dropped_volume


@pytest.mark.parametrize(("top", "kind", "field"), [
    (np.zeros(7), "ore", "top"),
    (np.full(61, np.nan), "ore", "top"),
    (None, "slag", "kind"),
])
def test_a_layer_with_a_malformed_top_or_kind_is_refused(top, kind, field):
    bed = layered_bed()
    with pytest.raises(InvalidInput) as refused:
        bed.with_layer(bed.top if top is None else top, "ore", kind)
    assert refused.value.field == field


def test_negative_or_non_finite_descents_are_refused():
    for volume in (-1.0, np.inf, np.nan):
        with pytest.raises(InvalidInput):
            descend(flat_bed(FURNACE, 2.0, 10), volume)


def test_trim_summarises_layers_wholly_below_the_memory_depth():
    bed = descend(layered_bed(charges=4), 120.0)
    trimmed = trim(bed, FURNACE, CONFIG.memory_depth)
    dropped = len(bed.kinds) - len(trimmed.kinds)
    assert 0 < dropped < len(bed.kinds) - 1
    assert trimmed.dropped_layers == dropped
    assert np.all(FURNACE.depth_of_volume(bed.tops[:dropped]) >= CONFIG.memory_depth)
    assert np.any(FURNACE.depth_of_volume(trimmed.tops[0]) < CONFIG.memory_depth)
    assert sum(trimmed.dropped_volume.values()) + total_volume(trimmed) == pytest.approx(total_volume(bed))
    assert trimmed.dropped_volume["ore"] == pytest.approx(sum(bed.layer_volumes()[:dropped][1::2]))


def test_trim_always_keeps_the_last_charge():
    bed = descend(layered_bed(charges=2), 2000.0)
    assert len(trim(bed, FURNACE, CONFIG.memory_depth).kinds) == 2


def test_the_bed_is_immutable():
    bed = layered_bed()
    with pytest.raises(ValueError):
        bed.tops[0, 0] = 0.0
    with pytest.raises(AttributeError):
        bed.base = bed.tops[0]


def test_the_bed_survives_json_exactly():
    bed = trim(descend(layered_bed(charges=4), 120.0), FURNACE, CONFIG.memory_depth)
    again = BurdenBed.from_dict(json.loads(json.dumps(bed.to_dict(), allow_nan=False)))
    assert np.array_equal(again.base, bed.base) and np.array_equal(again.tops, bed.tops)
    assert (again.materials, again.kinds, again.dropped_layers) == (bed.materials, bed.kinds, bed.dropped_layers)
    assert again.dropped_volume == bed.dropped_volume


def test_an_empty_bed_survives_json():
    bed = flat_bed(FURNACE, 1.4, 12)
    again = BurdenBed.from_dict(json.loads(json.dumps(bed.to_dict())))
    assert again.tops.shape == (0, 13) and np.array_equal(again.top, bed.top)


@pytest.mark.parametrize("change", [
    {"cells": 5},
    {"base_m3": [1.0, "x"]},
    {"kinds": ["slag"] * 6},
    {"materials": []},
    {"tops_m3": [[float("nan")] * 61] * 6},
])
def test_malformed_beds_are_refused(change):
    data = {**layered_bed().to_dict(), **change}
    with pytest.raises(InvalidInput):
        BurdenBed.from_dict(data)


def test_layer_structure_gives_physical_boundaries_oldest_first():
    bed = layered_bed()
    s = layer_structure(bed, FURNACE, CONFIG.memory_depth)
    assert s.radius.shape == s.depth.shape == (len(bed.kinds) + 1, bed.cells + 1)
    assert np.all(np.diff(s.radius, axis=1) > 0)
    assert np.all(np.diff(s.depth, axis=0) <= 1e-12)
    assert s.volume == pytest.approx(bed.layer_volumes())
    assert s.kinds == bed.kinds


@given(st.floats(0.0, 500.0), st.integers(0, 50))
def test_descent_is_additive_and_lossless(volume, seed):
    bed = layered_bed(cells=24, charges=1, seed=seed)
    once = descend(bed, 2 * volume)
    twice = descend(descend(bed, volume), volume)
    assert np.allclose(once.tops, twice.tops, rtol=1e-13, atol=1e-10)
    assert once.layer_volumes() == pytest.approx(bed.layer_volumes(), rel=1e-9, abs=1e-8)
