"""Charging ring by ring, batches, whole charges and many charges (paper Sect. 2.1.2-2.1.3 and 3.4)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from burden.model import BurdenChain, Scene
from burden.model.charging import ChargingMatrix, Gear, lay_batch, ring_angles, ring_volume, stream_start
from burden.model.descent import BurdenBed, boundary_points, descend_to_stock_line, flat_bed
from burden.model.errors import InvalidInput, PhysicallyImpossible
from burden.model.landing import BurdenSurface
from burden.model.profile import grid_nodes, volume_between
from burden.model.trajectory import Stream, solve_trajectories
from tests.paper import CONFIG, FURNACE

ORE, COKE = CONFIG.material("ore"), CONFIG.material("coke")
ALL = ("angles", "profile", "ratio_profile", "layers")
CHARGE_VOLUME = sum(CONFIG.batch_mass[m] / CONFIG.material(m).bulk_density for m in ("coke", "ore"))


def chain(outputs=ALL, effects=None, **numerics):
    return BurdenChain(CONFIG, Scene.build("improved", effects, outputs, numerics))


def rough_bed(cells=60, seed=1, depth=2.5):
    rng = np.random.default_rng(seed)
    rho = np.linspace(0, 1, cells + 1)
    z = depth + 0.3 * np.sin(9 * rho + rng.uniform(0, 6)) + 0.1 * rng.standard_normal(cells + 1)
    return BurdenBed(FURNACE.volume_above(z), np.empty((0, cells + 1)))


def test_ring_volume_is_batch_mass_over_density_over_rings():
    # Table 6 read unswapped (docs/model.md, "Errata"): 36,000 kg of ore at 1,800 kg/m^3 in the 14 rings of
    # O(42,40,38,35,31 / 3,3,3,3,2)
    assert ring_volume(36000.0, 1800.0, 14) == pytest.approx(20.0 / 14)
    with pytest.raises(InvalidInput):
        ring_volume(0.0, 1800.0, 14)


@pytest.mark.parametrize("bed", [flat_bed(FURNACE, 2.5, 60), rough_bed()], ids=["flat", "rough"])
def test_a_batch_lays_its_whole_volume_ring_by_ring(bed):
    gears = CONFIG.matrix.gears["ore"]
    points = np.linspace(2.6, 1.2, 14)
    after, record = lay_batch(FURNACE, bed, ORE, gears, [g.chute_angle for g in gears], 36000.0,
                              lambda i, top: points[i], stock_line=2.5, memory_depth=CONFIG.memory_depth)
    assert len(record.rings) == 14 and [r.gear for r in record.rings][:4] == [9, 9, 9, 8]
    assert all(r.residual <= 1e-6 for r in record.rings)
    assert record.laid_volume == pytest.approx(20.0, rel=1e-6)
    assert after.layer_volumes()[-1] == pytest.approx(20.0, rel=1e-6)
    start = descend_to_stock_line(bed, FURNACE, 2.5)[0]
    assert np.all(after.top <= start.top)
    assert after.kinds[-1] == "ore" and after.materials[-1] == "ore"


def test_each_ring_lands_where_its_aim_says():
    gears = (Gear(9, np.radians(40.0), 2), Gear(5, np.radians(30.0), 1))
    _, record = lay_batch(FURNACE, flat_bed(FURNACE, 2.0, 60), COKE, gears, [g.chute_angle for g in gears],
                          8800.0, lambda i, top: (2.4, 2.3, 1.4)[i], 2.0, CONFIG.memory_depth)
    assert [r.falling_point for r in record.rings] == [2.4, 2.3, 1.4]
    # phi_out = 24 + 0.3 alpha deg (the assumed repose model, docs/profile.md "Heaps") is used per ring, so the
    # apexes differ
    assert [r.chute_angle for r in record.rings] == pytest.approx(np.radians([40.0, 40.0, 30.0]))


def test_a_ring_that_reaches_no_surface_is_refused_naming_its_gear():
    gears = CONFIG.matrix.gears["coke"]
    with pytest.raises(PhysicallyImpossible, match="gear_9"):
        lay_batch(FURNACE, flat_bed(FURNACE, 2.0, 30), COKE, gears, [g.chute_angle for g in gears], 8800.0,
                  lambda i, top: np.nan, 2.0, CONFIG.memory_depth)


def test_a_stream_starts_at_the_chute_tip_or_at_the_valve_where_it_misses_the_chute():
    # docs/model.md, "Chute geometry": z_tip = -(l + h2) + l cos(alpha) + e sin(alpha) = -2.85 + 2.6 cos 40 + 0.8 sin 40
    assert stream_start(FURNACE, np.radians(40.0)) == (pytest.approx(-0.344055, abs=1e-6), "the chute tip")
    # below atan(e/l) = 17.1 deg the stream falls down the axis from the throttle valve, H0 = 4.15 m above P
    assert stream_start(FURNACE, np.radians(10.0)) == (pytest.approx(-7.0), "the throttle valve")


def test_a_batch_whose_heaps_would_reach_the_chute_suspension_is_refused_naming_the_gear():
    # four nominal batches' mass at the zero stock line: the coke's innermost heap alone would reach -3.1 m, over P
    bed = flat_bed(FURNACE, 0.0, 120)
    with pytest.raises(PhysicallyImpossible, match="above the chute's suspension point") as caught:
        chain().run(0.0, batches=[("coke", 4 * 8800.0), ("ore", 4 * 36000.0)], bed=bed)
    assert caught.value.field == "matrix.coke.gear_4"


def test_a_heap_above_the_chute_tip_that_feeds_it_is_a_warning_naming_the_gear():
    bed = flat_bed(FURNACE, 1.0, 120)
    high = chain().run(1.0, bed=bed)  # nominal batches at 1 m pile above the inner gears' tips
    said = [w for w in high.warnings if w.kind == "heap_above_stream"]
    assert ("ore", 5) in {(w.material, w.gear) for w in said}
    assert all("above the chute tip" in w.message for w in said)
    assert not [w for w in chain().run(1.4).warnings if w.kind == "heap_above_stream"]  # the paper's stock line


def test_a_surface_already_below_the_stock_line_is_a_warning():
    result = chain().run(2.0, bed=flat_bed(FURNACE, 3.0, 120))  # the surface lies 1 m below a 2 m stock line
    said = [w.message for w in result.warnings if w.kind == "stock_line_shortfall"]
    assert said and "lay 1.00 m below the 2 m stock line" in said[0]
    assert not [w for w in chain().run(2.0).warnings if w.kind == "stock_line_shortfall"]


@pytest.mark.parametrize("stock_line", [1.4, 3.0, 4.0])
def test_a_whole_charge_lays_the_batch_volumes(stock_line):
    result = chain().run(stock_line)
    p = result.profile
    assert [b.material for b in p.batches] == ["coke", "ore"]
    assert [b.volume for b in p.batches] == pytest.approx([8800 / 530, 20.0])
    assert result.bed.layer_volumes()[-2:] == pytest.approx([8800 / 530, 20.0], rel=1e-6)
    assert p.max_residual <= 1e-6
    charge = result.diagnostics.stages[1]
    assert charge.name == "charge" and charge.residuals["charge_volume_residual_m3"] < 1e-6 * 36.6


def test_both_batches_of_a_charge_are_charged_at_the_stock_line():
    p = chain().run(3.0).profile
    for b in p.batches:
        assert b.descent.stock_line == 3.0 and b.descent.shortfall == 0
    # the coke raised the surface at the rod, so the bed descended again before the ore
    ore = p.batches[1].descent
    assert ore.surface_depth < 3.0 and ore.volume > 0


def test_flat_landing_uses_the_corrected_falling_points():
    result = chain().run(3.0)
    ore = [a for a in result.angles if a.material == "ore"]
    heaps = result.profile.batches[1].rings
    # one nested heap per gear: its revolutions share the falling point and the slopes
    assert [r.falling_point for r in heaps] == pytest.approx([a.falling_point for a in ore])
    assert [r.rings for r in heaps] == [a.rings for a in ore]
    assert [r.chute_angle for r in heaps] == pytest.approx([a.corrected_angle for a in ore])


@pytest.mark.parametrize("bed", [flat_bed(FURNACE, 3.0, 120), rough_bed()], ids=["flat", "rough"])
def test_nested_heaps_of_a_gear_are_laid_exactly_as_one(bed):
    """max(f, h1, h2, h3) = max(f, h3) for heaps with one apex radius and one pair of slopes."""
    gears = CONFIG.matrix.gears["ore"]
    points = np.repeat([2.5, 2.3, 2.1, 1.8, 1.5], [g.rings for g in gears])
    angles = [g.chute_angle for g in gears]
    merged, merged_record = lay_batch(FURNACE, bed, ORE, gears, angles, 36000.0, points, 3.0, CONFIG.memory_depth)
    ring_by_ring, record = lay_batch(FURNACE, bed, ORE, gears, angles, 36000.0, lambda i, top: points[i], 3.0,
                                     CONFIG.memory_depth)
    assert len(merged_record.rings) == 5 and len(record.rings) == 14
    depth = FURNACE.depth_of_volume
    assert np.max(np.abs(depth(merged.top) - depth(ring_by_ring.top))) < 1e-5
    assert merged_record.laid_volume == pytest.approx(record.laid_volume, rel=1e-6)


def test_surface_landing_follows_each_ring_to_the_current_surface():
    flat = chain().run(3.0).profile.batches[1].rings
    surface = chain(effects={"landing": "surface"}).run(3.0).profile.batches[1].rings
    # the burden surface lies above the stock line inward of the ridge: rings land shorter there
    assert surface[-1].falling_point < flat[-1].falling_point - 0.1
    assert all(r.residual <= 1e-6 for r in surface)


def aim_ring_by_ring(furnace, material, gears, angles, falling_points, effects, ode_rtol):
    """:func:`~burden.model.charging.aim_at_surface` with each ring slid down the chute on its own."""
    stream = Stream.of(material, furnace, effects)
    angles = ring_angles(gears, angles)

    def aim(ring, surface):
        landing = BurdenSurface(*boundary_points(furnace, grid_nodes(surface.size - 1), surface))
        return float(solve_trajectories(furnace, stream, angles[ring], landing, effects, ode_rtol).falling_point)

    return aim


@pytest.mark.parametrize("coriolis", [False, True])
def test_surface_landing_slides_each_gear_down_the_chute_once(coriolis, monkeypatch):
    """The slide does not depend on the surface: one per batch plan (its gears together), not one per
    ring of each charge, and the rings land where ring-by-ring slides put them (to the ODE's
    tolerance with it)."""
    import burden.model.charging as charging

    def falling_points():
        batches = chain(("profile",), {"landing": "surface", "coriolis": coriolis}).run(3.0).profile.batches
        return [r.falling_point for b in batches for r in b.rings]

    slid, chute_slide = [], charging.chute_slide
    monkeypatch.setattr(charging, "chute_slide", lambda furnace, stream, angles, *args: slid.append(np.size(angles))
                        or chute_slide(furnace, stream, angles, *args))
    batched = falling_points()
    assert slid == [len(CONFIG.matrix.gears[m]) for m in CONFIG.matrix.sequence]  # the plans serve the warm-ups too
    monkeypatch.setitem(charging.AIMS, "surface", aim_ring_by_ring)
    ring_by_ring = falling_points()
    assert batched == (pytest.approx(ring_by_ring, abs=1e-7) if coriolis else ring_by_ring)


def test_the_warmup_converges_by_the_second_charge():
    changes = [chain(("profile",), warmup_charges=k).run(3.0).diagnostics.stages[1].residuals
               ["warmup_surface_change_m"] for k in (1, 2, 3)]
    assert changes[0] > 0.1
    assert changes[1] < 0.01 and changes[2] < changes[1] / 10


def distance_to(reference, other):
    rho = np.linspace(0, 1, 101)

    def on(r):
        return np.interp(rho, r.fractional_radius, r.ore_fraction)

    return float(np.sqrt(np.mean((on(other) - on(reference)) ** 2)))


@pytest.mark.parametrize("stock_line", [3.0, 4.0])
def test_corrected_angles_keep_the_ore_distribution_of_the_specified_stock_line(stock_line):
    """The paper's central claim (Sect. 3.4, Figs. 12-13) with its matrices."""
    ratio = chain(("ratio_profile",))
    specified = ratio.run(1.4).ratio_profile
    corrected = ratio.run(stock_line).ratio_profile
    nominal = ratio.run(stock_line, reference_stock_line=stock_line).ratio_profile
    assert distance_to(specified, corrected) < 0.6 * distance_to(specified, nominal)


def test_a_thousand_charges_stay_finite_in_bounded_memory():
    c = chain(("ratio_profile", "layers"), grid_cells=30)
    bed = flat_bed(FURNACE, 1.4, 30)
    charged = sizes = 0
    rng = np.random.default_rng(7)
    for _ in range(1000):
        result = c.run(1.4 + rng.uniform(0.0, 1.5), bed=bed)
        bed = result.bed
        charged += CHARGE_VOLUME
        sizes = max(sizes, len(bed.kinds))
    assert sizes <= 20 and bed.dropped_layers >= 1900
    assert np.isfinite(bed.tops).all() and np.isfinite(result.ratio_profile.ore_fraction).all()
    kept = volume_between(bed.base, bed.top, bed.cells)
    assert kept + sum(bed.dropped_volume.values()) == pytest.approx(charged, rel=1e-6)
    assert np.max(FURNACE.depth_of_volume(bed.base)) < CONFIG.memory_depth + 3.0


angles = st.floats(*np.degrees(CONFIG.tilt_range))
gear_lists = st.lists(st.tuples(angles, st.integers(1, 4)), min_size=1, max_size=6)


def batch_masses(material: str):
    """Batches [kg] of ``material`` over the furnace file's band around its nominal batch."""
    return st.floats(*(CONFIG.batch_mass[material] * b for b in CONFIG.batch_mass_band))


@given(gear_lists, gear_lists, batch_masses("coke"), batch_masses("ore"), st.floats(*CONFIG.stock_line_range),
       st.sampled_from(["stock_line", "surface"]))
def test_any_valid_charge_gives_finite_bounded_profiles(coke_rows, ore_rows, coke_mass, ore_mass, stock_line,
                                                         landing):
    """Over the furnace file's whole box: every tilt, batches across the band, every operating stock line."""
    matrix = ChargingMatrix({m: tuple(Gear(9 - i, np.radians(a), n) for i, (a, n) in enumerate(rows))
                             for m, rows in (("coke", coke_rows), ("ore", ore_rows))})
    c = chain(effects={"landing": landing}, grid_cells=40, warmup_charges=1)
    try:
        result = c.run(stock_line, matrix=matrix, batches=[("coke", coke_mass), ("ore", ore_mass)])
    except PhysicallyImpossible as exc:
        # heaps piled above a chute tip on a high stock line (either landing): refused with the gear named
        assert "gear" in exc.field and "chute" in exc.reason
        return
    r = result.ratio_profile
    assert np.isfinite(r.ore_thickness).all() and np.isfinite(r.coke_thickness).all()
    defined = r.ore_fraction[np.isfinite(r.ore_fraction)]
    assert defined.size > 0 and np.all((defined >= 0) & (defined <= 1))
    assert np.all(np.isnan(r.ore_to_coke) | (r.coke_thickness >= r.min_coke_thickness))
    assert np.isfinite(result.profile.surface.depth).all()
    for b in result.profile.batches:
        assert b.laid_volume == pytest.approx(b.volume, rel=1e-5)
    boundaries = result.bed.boundaries
    assert np.all(np.diff(boundaries, axis=0) <= 1e-9)  # each layer on or above the one below
