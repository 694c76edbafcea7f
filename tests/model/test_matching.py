"""The corrections measured against the paper's goal, a stable ore/coke profile (docs/model.md,
"Which correction keeps the profile"), and the profile match (model/matching.py)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from burden.model import BurdenChain, Scene
from burden.model.charging import ChargingMatrix, Gear
from burden.model.correction import CORRECTIONS
from burden.model.descent import flat_bed
from burden.model.errors import InvalidInput, UnknownName
from burden.model.matching import ordered_angles, ordered_parameters, profile_distance
from tests.paper import CONFIG, FURNACE

STOCK_LINES = (3.0, 4.0)


def chain(correction, *outputs):
    return BurdenChain(CONFIG, Scene.build(outputs=outputs or ("angles", "ratio_profile"), correction=correction))


def rms(a, b):
    return float(np.sqrt(np.mean(np.square(profile_distance(a, b)))))


@pytest.fixture(scope="module")
def distances():
    """RMS ore-fraction distance from the 1.4 m profile of each correction, at 3 and 4 m."""
    reference = chain("eq12").run(1.4).ratio_profile.ore_fraction
    runs = {name: {h: chain(name).run(h) for h in STOCK_LINES} for name in CORRECTIONS}
    return {name: {h: rms(run.ratio_profile.ore_fraction, reference) for h, run in by_line.items()}
            for name, by_line in runs.items()}, runs


@pytest.mark.parametrize("stock_line", STOCK_LINES)
def test_the_path_line_keeps_the_profile_better_than_eq_12(distances, stock_line):
    rms_of, _ = distances
    assert rms_of["path_line"][stock_line] <= 0.6 * rms_of["eq12"][stock_line]


@pytest.mark.parametrize("stock_line", STOCK_LINES)
def test_the_profile_match_halves_eq_12_and_beats_the_path_line(distances, stock_line):
    rms_of, runs = distances
    assert rms_of["ratio_profile"][stock_line] <= 0.5 * rms_of["eq12"][stock_line]
    assert rms_of["ratio_profile"][stock_line] <= rms_of["path_line"][stock_line]
    stage = runs["ratio_profile"][stock_line].diagnostics.stages[0]
    assert stage.residuals["ore_fraction_rms"] <= stage.residuals["ore_fraction_rms_start"]
    assert stage.residuals["charge_evaluations"] > stage.residuals["match_iterations"] >= 1
    assert stage.tolerances["match_tolerance"] > 0


@pytest.mark.parametrize("stock_line", STOCK_LINES)
def test_the_profile_match_keeps_each_materials_gears_in_order_and_in_the_tilt_range(distances, stock_line):
    _, runs = distances
    low, high = CONFIG.tilt_range
    for material in ("ore", "coke"):
        angles = [a.corrected_angle for a in runs["ratio_profile"][stock_line].angles if a.material == material]
        assert all(low <= a <= high for a in angles)
        assert angles == sorted(angles, reverse=True)  # the matrix lists them outermost (steepest) first


def test_each_gear_of_the_match_reports_the_falling_point_it_settled_on(distances):
    _, runs = distances
    for gear in runs["ratio_profile"][3.0].angles:
        assert gear.status == "ok" and gear.residual == 0.0
        assert gear.target_falling_point == pytest.approx(gear.falling_point, abs=1e-12)
    assert runs["ratio_profile"][3.0].diagnostics.correction == "ratio_profile"


def test_a_gear_the_path_line_cannot_correct_is_not_moved_by_the_match():
    # at 4.5 m coke gear 4's path-line target lies inward of every angle's falling point
    path = {(g.material, g.gear): g for g in chain("path_line", "angles").run(4.5).angles}
    matched = {(g.material, g.gear): g for g in chain("ratio_profile").run(4.5).angles}
    gear = matched[("coke", 4)]
    assert gear.status == path[("coke", 4)].status == "unreachable"
    assert gear.corrected_angle == pytest.approx(path[("coke", 4)].corrected_angle, abs=1e-12)
    assert gear.residual > 0  # how far the nearest feasible angle lands off, not 0
    assert gear.residual == pytest.approx(abs(gear.falling_point - gear.target_falling_point), abs=1e-12)
    coke = [g.corrected_angle for (m, _), g in matched.items() if m == "coke"]
    assert coke == sorted(coke, reverse=True)


def test_the_scene_names_the_correction_and_the_furnace_file_gives_the_default():
    assert BurdenChain(CONFIG).correction == "eq12"
    assert chain("path_line").run(3.0).diagnostics.correction == "path_line"
    with pytest.raises(UnknownName, match="eq12, path_line, ratio_profile") as caught:
        Scene.build(correction="wall")
    assert caught.value.field == "scene.correction"


@pytest.mark.parametrize("correction", ["eq12", "path_line"])
def test_a_correction_table_follows_the_scenes_target(correction):
    table = chain(correction, "angles").correction_table([1.4, 3.0]).corrections
    single = chain(correction, "angles").run(3.0)
    assert table.corrected_angle[1] == pytest.approx([a.corrected_angle for a in single.angles], abs=1e-12)
    assert table.corrected_angle[0].tolist() == [g.chute_angle for _, g in CONFIG.matrix.rows()]


def test_a_correction_table_refuses_the_profile_match():
    with pytest.raises(InvalidInput, match="closed-form target") as caught:
        chain("ratio_profile", "angles").correction_table([3.0])
    assert caught.value.field == "scene.correction"


def test_at_the_reference_stock_line_every_correction_gives_the_nominal_angles():
    nominal = [g.chute_angle for _, g in CONFIG.matrix.rows()]
    for name in ("eq12", "path_line"):
        assert [a.corrected_angle for a in chain(name, "angles").run(1.4).angles] == nominal


@given(st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5), st.floats(0.0, 0.4), st.floats(0.5, 1.2))
def test_ordered_angles_keep_the_nominal_order_inside_the_bounds_and_invert(u, low, high):
    groups, bounds = [np.array([4, 2, 0]), np.array([1, 3])], [(low, high), (low, high)]
    angles = ordered_angles(np.array(u), groups, bounds, np.full(5, np.nan))
    for gears in groups:
        assert np.all(np.diff(angles[gears]) >= 0)
        assert np.all((angles[gears] >= low) & (angles[gears] <= high + 1e-15))
    again = ordered_angles(ordered_parameters(angles, groups, bounds), groups, bounds, np.full(5, np.nan))
    assert again == pytest.approx(angles, abs=1e-12)


@pytest.mark.parametrize("correction", sorted(CORRECTIONS))
def test_a_centre_coke_gear_is_charged_on_the_axis(correction):
    coke = CONFIG.matrix.gears["coke"] + (Gear(3, math.radians(10.0), 2),)
    result = chain(correction, "angles", "profile", "ratio_profile").run(
        3.0, matrix=CONFIG.matrix.with_gears({"coke": coke}))
    [centre] = [a for a in result.angles if a.gear == 3]
    assert (centre.status, centre.corrected_angle, centre.falling_point) == ("axis_fall", math.radians(10.0), 0.0)
    [heap] = [r for b in result.profile.batches for r in b.rings if r.gear == 3]
    assert heap.falling_point == 0.0 and heap.rings == 2
    assert result.ratio_profile.ore_fraction[0] == pytest.approx(0.0, abs=1e-9)


def test_a_dump_with_a_centre_coke_gear_lays_its_heap_on_the_axis():
    coke = ChargingMatrix({"coke": (Gear(9, math.radians(41.0), 3), Gear(3, math.radians(10.0), 2))}, ("coke",))
    result = chain("eq12", "angles", "profile").run(2.0, matrix=coke, batches=[("coke", 8800.0)],
                                                    bed=flat_bed(FURNACE, 2.0, 60))
    assert [a.status for a in result.angles] == ["ok", "axis_fall"]
    surface = result.bed.surface(FURNACE)
    assert surface.depth[0] == surface.depth.min()  # the centre heap's apex is the highest point
