"""The apex search on the piecewise cubic V(z_a) against the search it replaced (docs/profile.md, "Heaps").

The reference is the previous solver, written out here without the model's heap code: the heap's
depth on each ray from its three pieces picked by their conditions, ``W`` from
``Furnace.volume_above``, and ``V`` and ``dV/dz_a`` summed over the rays at every iterate, with
the same first guess and the same safeguarded Newton steps.
"""

import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from burden.model import default_furnace
from burden.model.furnace import Furnace
from burden.model.profile import (
    MAX_HEAP_ITERATIONS,
    VOLUME_FLOOR,
    AddedVolume,
    HeapRays,
    _column,
    _grid_rays,
    _Surface,
    grid_nodes,
    grid_weights,
    lay_heap,
    lay_heaps,
    repose_slopes,
)

FURNACE = default_furnace().furnace
FURNACES = [FURNACE, Furnace(stack_angle=np.pi / 2), Furnace(throat_height=0.0)]
CELLS = [4, 5, 16, 60, 120, 200, 1000, 4096]


@dataclass
class Reference:
    apex_depth: float
    depth: np.ndarray
    volume_coordinate: np.ndarray
    iterations: int


def reference_heap(furnace, W_old, z_old, volume, r_f, inner, outer, tolerance=1e-6):
    tan_in, tan_out = repose_slopes(furnace, inner, outer)
    R, Hh, c = furnace.throat_radius, furnace.throat_height, furnace.wall_slope
    cells = W_old.size - 1
    rho, w = grid_nodes(cells), grid_weights(cells)
    inside = rho * R <= r_f
    throat_offset = np.where(inside, tan_in, -tan_out) * (r_f - rho * R)
    apex_line = r_f - rho * (R - c * Hh)
    inner_lift, outer_lift = 1 / (1 + tan_in * c * rho), 1 / (1 - tan_out * c * rho)

    def heap_at(apex):
        in_throat = apex + throat_offset <= Hh
        on_inner = inside & (apex * c * rho <= apex_line * (1 + tan_in * c * rho) - c * rho * tan_in * apex_line)
        lift = np.where(in_throat, 1.0, np.where(on_inner, inner_lift, outer_lift))
        offset = np.where(in_throat, throat_offset, np.where(on_inner, tan_in, -tan_out) * apex_line)
        return (apex + offset) * lift, lift

    radius = rho * furnace.wall_radius(z_old)
    floor = float(np.interp(r_f, radius, z_old))
    ring = math.sqrt(volume / (math.pi * max(r_f, 1e-9) * (1 / tan_in + 1 / tan_out)))
    cone = (3 * volume * tan_out**2 / math.pi) ** (1 / 3)
    trial, empty = floor - min(ring, cone), float(z_old.max())
    deep, shallow = empty, -math.inf
    allowed = max(tolerance * volume, VOLUME_FLOOR)
    for iteration in range(1, MAX_HEAP_ITERATIONS + 1):  # noqa: B007 (the count is read after the loop)
        apex = trial
        z_heap, lift = heap_at(apex)
        W_heap = furnace.volume_above(z_heap)
        gain = W_old - W_heap
        excess = float(w @ np.maximum(gain, 0)) - volume
        if abs(excess) <= allowed:
            break
        shallow, deep = (apex, deep) if excess > 0 else (shallow, apex)
        slope = -float((w * (gain > 0)) @ (np.pi * furnace.wall_radius(z_heap) ** 2 * lift))
        trial = apex - excess / slope if slope < 0 else -math.inf
        if not shallow < trial < deep:
            trial = 0.5 * (shallow + deep) if math.isfinite(shallow) else empty - 2 * max(empty - apex, 0.05)
    return Reference(apex, np.minimum(z_old, z_heap), np.minimum(W_old, W_heap), iteration)


def surface(furnace, cells, seed, mean, shape):
    rng = np.random.default_rng(seed)
    rho = grid_nodes(cells)
    z = {"flat": np.full(rho.size, mean),
         "rough": mean + 0.4 * (np.sin(7 * rho + rng.uniform(0, 6)) * rng.uniform(0.3, 1)
                                + 0.3 * rng.standard_normal(rho.size)),
         "slanted": mean + rng.uniform(-1, 1) * rho**2}[shape]
    return furnace.volume_above(z), z


@given(st.sampled_from(range(len(FURNACES))), st.sampled_from(CELLS), st.integers(0, 10_000),
       st.floats(0.3, 6.0), st.sampled_from(["flat", "rough", "slanted"]), st.floats(0.0, 1.4 * 3.0),
       st.floats(-9, 3.7), st.floats(5.0, 60.0), st.floats(5.0, 60.0))
def test_the_apex_search_gives_the_heaps_of_the_search_on_the_rays(furnace, cells, seed, mean, shape, r_f,
                                                                   log_volume, inner, outer):
    """Throat, stack and both; the axis, the wall and beyond it; 1e-9 to 5,000 m^3; 4 to 4,096 cells."""
    furnace = FURNACES[furnace]
    W, z = surface(furnace, cells, seed, mean, shape)
    volume, inner, outer = 10.0**log_volume, math.radians(inner), math.radians(outer)
    heap = lay_heap(furnace, W, z, volume, r_f, inner, outer)
    reference = reference_heap(furnace, W, z, volume, r_f, inner, outer)
    assert heap.apex_depth == pytest.approx(reference.apex_depth, abs=1e-9, rel=0)
    np.testing.assert_allclose(heap.depth, reference.depth, rtol=0, atol=1e-9)
    np.testing.assert_allclose(heap.volume_coordinate, reference.volume_coordinate, rtol=1e-12, atol=1e-9)
    # Where V meets the tolerance within rounding (seen at the 1e-12 m^3 floor), one search may
    # stop a step before the other, at the same apex.
    assert abs(heap.iterations - reference.iterations) <= 1
    assert abs(heap.volume - volume) <= max(1e-6 * volume, VOLUME_FLOOR)


@pytest.mark.parametrize("mean", [1.0, 2.0, 3.5])
def test_heaps_laid_together_are_the_heaps_laid_one_by_one(mean):
    W, z = surface(FURNACE, 120, 7, mean, "rough")
    volumes, falling_points = [8.6, 8.6, 8.6, 5.7, 1e-6, 40.0], [2.6, 2.4, 2.2, 1.9, 1.5, 0.0]
    inner, outers = math.radians(28), [math.radians(a) for a in (33.0, 32.4, 31.8, 30.9, 29.7, 27.0)]
    together = lay_heaps(FURNACE, W, z, volumes, falling_points, inner, outers)
    for volume, r_f, outer, heap in zip(volumes, falling_points, outers, together):
        alone = lay_heap(FURNACE, W, z, volume, r_f, inner, outer)
        for field in ("volume_coordinate", "depth"):
            np.testing.assert_array_equal(getattr(heap, field), getattr(alone, field))
        assert (heap.apex_depth, heap.volume, heap.iterations) == (alone.apex_depth, alone.volume, alone.iterations)
        W, z = alone.volume_coordinate, alone.depth


@pytest.mark.parametrize("furnace", FURNACES, ids=["default", "vertical_wall", "no_throat"])
def test_the_column_is_the_furnace_volume(furnace):
    z = np.linspace(-3.0, 14.0, 301)
    rows = np.empty((2, z.size))
    _column(furnace).volume(z, out=rows)
    np.testing.assert_allclose(rows[0], furnace.volume_above(z), rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(rows[1], np.maximum(z - furnace.throat_height, 0.0))


@pytest.mark.parametrize("furnace", FURNACES, ids=["default", "vertical_wall", "no_throat"])
def test_the_expansion_is_w_on_each_piece_continued(furnace):
    """The throat's W continued below H_h is pi R^2 z; the stack's continued above it is its cubic."""
    rays = _grid_rays(furnace, 40)
    heap = HeapRays.of(rays, 2.1, *repose_slopes(furnace, math.radians(30), math.radians(34)))
    e = np.zeros((4, 3, 41))
    _column(furnace).expansion(heap.lift, heap.base, out=e, stack=True)
    R, Hh, c = furnace.throat_radius, furnace.throat_height, furnace.wall_slope
    for apex in (-2.0, 0.4, 1.7, 3.0, 6.5):
        z = apex * heap.lift + heap.base
        b = z[1:] - Hh
        stack = np.pi * (R**2 * Hh + R**2 * b + R * c * b**2 + c**2 * b**3 / 3)
        expanded = sum(e[k] * apex**k for k in range(4))
        np.testing.assert_allclose(expanded[0], np.pi * R**2 * z[0], rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(expanded[1:], stack, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("mean, shape", [(1.2, "flat"), (2.6, "rough"), (1.7, "slanted")])
def test_the_cubic_is_the_added_volume_and_its_slope(mean, shape):
    W, z = surface(FURNACE, 120, 3, mean, shape)
    tan_in, tan_out = repose_slopes(FURNACE, math.radians(30), math.radians(34))
    rays, weights = _grid_rays(FURNACE, 120), grid_weights(120)
    old = _Surface.of(FURNACE, W, z)
    heap = HeapRays.of(rays, 1.9, tan_in, tan_out)
    shares = AddedVolume.shares(heap, rays.column, weights, stack=True)
    radius = rays.radius(old.below)
    contact = z - np.maximum(tan_in * (1.9 - radius), -tan_out * (1.9 - radius))
    added = AddedVolume.on(old, weights, heap, shares, contact)
    for apex in np.linspace(z.min() - 2.0, z.max() + 0.1, 37):
        W_heap = FURNACE.volume_above(heap.depth(apex))
        volume, slope = added.at(apex)
        assert volume == pytest.approx(float(weights @ np.maximum(W - W_heap, 0.0)), rel=1e-12, abs=1e-12)
        step = 1e-6
        numeric = (added.at(apex + step)[0] - added.at(apex - step)[0]) / (2 * step)
        assert slope == pytest.approx(numeric, rel=1e-5, abs=1e-6)
