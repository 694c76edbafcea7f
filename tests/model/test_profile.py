"""The burden profile model: heap geometry and volume conservation (Eq. 4; docs/profile.md, "Heaps")."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import brentq

from burden.model import default_furnace
from burden.model.errors import InvalidInput, PhysicallyImpossible
from burden.model.furnace import Furnace
from burden.model.profile import grid_nodes, grid_weights, heap_depth, lay_heap, volume_between

FURNACE = default_furnace().furnace
R, HH = FURNACE.throat_radius, FURNACE.throat_height
ORE_IN, ORE_OUT = np.radians(28.0), np.radians(32.0)


def level(depth, cells=120):
    z = np.full(cells + 1, float(depth))
    return FURNACE.volume_above(z), z


def rough(cells, seed, mean=3.0, amplitude=0.4):
    """A surface with bumps on every scale, in the stack below the throat."""
    rng = np.random.default_rng(seed)
    rho = grid_nodes(cells)
    z = mean + amplitude * (np.sin(7 * rho + rng.uniform(0, 6)) * rng.uniform(0.3, 1)
                            + 0.3 * rng.standard_normal(rho.size))
    return FURNACE.volume_above(z), z


def test_grid_weights_integrate_d_rho_squared_exactly():
    for cells in (4, 37, 120):
        assert grid_weights(cells).sum() == pytest.approx(1.0, abs=1e-14)
        # the trapezoidal rule in rho^2 integrates W = rho^2 exactly: integral of s ds = 1/2
        assert np.dot(grid_weights(cells), grid_nodes(cells) ** 2) == pytest.approx(0.5, abs=1e-14)


def test_volume_between_level_surfaces_is_the_furnace_volume_between_them():
    upper, _ = level(1.0)
    lower, _ = level(3.0)
    # throat cylinder 1.0-1.7 m, then the frustum 1.7-3.0 m
    c = 1 / np.tan(np.radians(83.0))
    frustum = np.pi / (3 * c) * ((R + 1.3 * c) ** 3 - R**3)
    assert volume_between(lower, upper, 120) == pytest.approx(np.pi * R**2 * 0.7 + frustum, rel=1e-12)


def test_heap_depth_in_the_throat_by_hand():
    # Sect. 2.1.2: z = z_a + tan(phi) |r - r_f|; rho 0.5 -> r = 1.5 m inside r_f = 2 m, phi_in 45 deg
    z = heap_depth(FURNACE, np.array([0.5, 0.9]), 0.2, 2.0, np.radians(45.0), np.radians(30.0))
    assert z == pytest.approx([0.2 + 0.5, 0.2 + np.tan(np.radians(30.0)) * 0.7], abs=1e-14)


def test_heap_depth_in_the_stack_by_hand():
    # On the wall ray rho = 1 with r_f = R and phi_out = 45 deg: z - z_a = r_w(z) - R = (z - H_h) c,
    # so z = (z_a - H_h c) / (1 - c).
    c = FURNACE.wall_slope
    z = heap_depth(FURNACE, np.array([1.0]), 2.0, R, np.radians(20.0), np.radians(45.0))
    assert z[0] == pytest.approx((2.0 - HH * c) / (1 - c), abs=1e-13)


@pytest.mark.parametrize("seed", range(6))
def test_heap_depth_solves_its_defining_equation_on_every_ray(seed):
    rng = np.random.default_rng(seed)
    rho = grid_nodes(40)
    apex, r_f = rng.uniform(-1, 6), rng.uniform(0, 3.8)
    inner, outer = np.radians(rng.uniform(5, 60, 2))
    z = heap_depth(FURNACE, rho, apex, r_f, inner, outer)
    for zj, rj in zip(z, rho):
        def gap(depth, ray=rj):
            r = ray * FURNACE.wall_radius(depth)
            return depth - apex - np.tan(inner if r <= r_f else outer) * abs(r - r_f)
        assert zj == pytest.approx(brentq(gap, -50, 50, xtol=1e-13), abs=1e-11)


def ring_heap_volume(r_f, height, inner, outer):
    """Eq. 4 by hand: a triangular ring heap on a flat floor (Pappus: area x 2 pi x centroid radius)."""
    a, b = height / np.tan(inner), height / np.tan(outer)
    return np.pi * height * (a * (r_f - a / 3) + b * (r_f + b / 3))


@pytest.mark.parametrize("r_f, height", [(1.5, 0.5), (2.0, 0.3), (0.9, 0.45)])
def test_heap_on_a_flat_floor_in_the_throat_matches_the_closed_form(r_f, height):
    W, z = level(1.0, cells=1000)
    heap = lay_heap(FURNACE, W, z, ring_heap_volume(r_f, height, ORE_IN, ORE_OUT), r_f, ORE_IN, ORE_OUT, 1e-10)
    assert heap.apex_depth == pytest.approx(1.0 - height, abs=2e-6)
    assert heap.residual <= 1e-10


def test_cone_on_the_axis_matches_the_closed_form():
    height = 0.4
    base = height / np.tan(ORE_OUT)
    W, z = level(1.0, cells=1000)
    heap = lay_heap(FURNACE, W, z, np.pi * base**2 * height / 3, 0.0, ORE_IN, ORE_OUT, 1e-10)
    assert heap.apex_depth == pytest.approx(1.0 - height, abs=2e-5)


def test_apex_converges_with_the_grid():
    volume = ring_heap_volume(1.5, 0.5, ORE_IN, ORE_OUT)
    errors = [abs(lay_heap(FURNACE, *level(1.0, n), volume, 1.5, ORE_IN, ORE_OUT, 1e-12).apex_depth - 0.5)
              for n in (60, 240, 960)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < errors[0] / 20


@pytest.mark.parametrize("surface", ["flat", "rough"])
@pytest.mark.parametrize("r_f", [0.0, 0.4, 1.7, R, 3.2, 4.0])
@pytest.mark.parametrize("volume", [1e-9, 1e-3, 1.43, 40.0, 5e3])
def test_every_heap_holds_the_ring_volume_within_the_tolerance(surface, r_f, volume):
    W, z = level(2.2) if surface == "flat" else rough(120, seed=int(r_f * 10))
    heap = lay_heap(FURNACE, W, z, volume, r_f, ORE_IN, ORE_OUT, 1e-6)
    laid = volume_between(W, heap.volume_coordinate, 120)
    assert abs(laid - volume) <= max(1e-6 * volume, 1e-12)
    assert heap.residual <= 1e-6 or abs(laid - volume) <= 1e-12
    assert heap.volume == pytest.approx(laid, rel=1e-9, abs=1e-13)
    assert np.all(heap.volume_coordinate <= W) and np.all(heap.depth <= z)
    assert np.all(np.isfinite(heap.depth))
    assert np.allclose(FURNACE.volume_above(heap.depth), heap.volume_coordinate, rtol=1e-12, atol=1e-9)


def test_a_heap_against_the_wall_slopes_only_inward():
    W, z = level(2.0)
    heap = lay_heap(FURNACE, W, z, 2.0, float(FURNACE.wall_radius(2.0)), ORE_IN, ORE_OUT)
    raised = z - heap.depth
    assert raised[-1] == raised.max() > 0
    assert np.all(np.diff(raised[raised > 0]) >= -1e-12)


def test_a_heap_over_the_axis_covers_it():
    W, z = level(1.2)
    heap = lay_heap(FURNACE, W, z, 5.0, 0.2, ORE_IN, ORE_OUT)
    assert heap.depth[0] < 1.2 and heap.depth[0] > heap.apex_depth


def test_a_very_large_ring_fills_the_whole_cross_section():
    W, z = level(3.0)
    heap = lay_heap(FURNACE, W, z, 500.0, 1.5, ORE_IN, ORE_OUT)
    assert np.all(heap.depth < 3.0)
    assert heap.residual <= 1e-6 and heap.iterations < 30


def test_a_tiny_ring_raises_the_surface_near_the_falling_point_only():
    W, z = level(3.0)
    heap = lay_heap(FURNACE, W, z, 1e-6, 2.0, ORE_IN, ORE_OUT)
    r = grid_nodes(120) * FURNACE.wall_radius(z)
    moved = heap.depth < z
    assert moved.any() and np.all(np.abs(r[moved] - 2.0) < 0.1)


@pytest.mark.parametrize("kwargs, error", [
    ({"ring_volume": 0.0}, InvalidInput),
    ({"ring_volume": np.nan}, InvalidInput),
    ({"falling_point": -0.1}, InvalidInput),
    ({"outer": np.radians(85.0)}, PhysicallyImpossible),
    ({"inner": 0.0}, PhysicallyImpossible),
])
def test_invalid_heaps_are_refused(kwargs, error):
    W, z = level(2.0)
    args = {"ring_volume": 1.0, "falling_point": 1.5, "inner": ORE_IN, "outer": ORE_OUT, **kwargs}
    with pytest.raises(error):
        lay_heap(FURNACE, W, z, **args)


def test_grid_sizes_out_of_range_are_refused():
    with pytest.raises(InvalidInput, match="grid_cells"):
        grid_nodes(2)


def test_a_vertical_stack_wall_is_a_cylinder():
    cylinder = Furnace(stack_angle=np.pi / 2)
    W = np.full(61, float(cylinder.volume_above(3.0)))
    heap = lay_heap(cylinder, W, np.full(61, 3.0), 1.0, 1.5, ORE_IN, ORE_OUT)
    assert heap.residual <= 1e-6


@given(st.integers(0, 10_000), st.floats(0.0, 1.3 * R), st.floats(-9, 3.5), st.floats(5.0, 60.0),
       st.floats(5.0, 60.0), st.sampled_from([16, 60, 200]), st.booleans())
def test_heaps_conserve_volume_and_never_lower_the_surface(seed, r_f, log_volume, inner, outer, cells, flat):
    W, z = level(2.5, cells) if flat else rough(cells, seed)
    volume = 10.0**log_volume
    heap = lay_heap(FURNACE, W, z, volume, r_f, np.radians(inner), np.radians(outer), 1e-6)
    assert np.all(np.isfinite(heap.volume_coordinate))
    assert np.all(heap.volume_coordinate <= W)
    assert abs(volume_between(W, heap.volume_coordinate, cells) - volume) <= max(1e-6 * volume, 1e-12) * 1.0001
