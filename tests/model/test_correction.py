"""The chute-angle correction (Sect. 3.4, Eq. 12; docs/model.md, "Correction")."""

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from burden.model import default_furnace
from burden.model.correction import (
    TARGETS,
    RootSearch,
    correct_angles,
    correct_angles_table,
    eq12_target,
    path_line_target,
    target_falling_point,
)
from burden.model.effects import Effects
from burden.model.errors import InvalidInput, UnknownName
from burden.model.landing import FlatStockLine, Launch
from burden.model.trajectory import Stream, Trajectories, free_falling_point, solve_trajectories

COT_83 = 0.1227845609029046


@pytest.fixture(scope="module")
def config():
    return default_furnace()


@pytest.fixture(scope="module")
def matrix(config):
    rows = config.matrix.rows()
    stream = Stream.of([config.material(m) for m, _ in rows], config.furnace, Effects())
    return stream, np.array([g.chute_angle for _, g in rows])


def test_eq_12_target_falling_point(config):
    # L' = L + r_w(h) - r_w(h_ref): 2.0 + (3.0 - H_h) cot(83 deg) with H_h = 1.7 m and h_ref = 1.4 m in the throat
    furnace = config.furnace
    assert eq12_target(2.0, 3.0, 1.4, furnace) == pytest.approx(2.0 + 1.3 * COT_83, rel=1e-12)
    assert target_falling_point(2.0, 3.0, 1.4, furnace) == eq12_target(2.0, 3.0, 1.4, furnace)


@pytest.mark.parametrize("stock_line", [0.2, 1.0, 1.4, 1.6, 1.7])
def test_eq_12_moves_no_target_inside_the_throat_on_either_side_of_the_reference(config, stock_line):
    assert eq12_target(2.0, stock_line, 1.4, config.furnace) == 2.0


@pytest.mark.parametrize("stock_line, reference", [(3.0, 1.4), (4.0, 1.4), (4.0, 1.0), (2.5, 2.0), (6.0, 3.0)])
def test_eq_12_shift_below_the_throat_is_the_papers_hd_over_tan_beta(config, stock_line, reference):
    # L + H_d/tan(beta_s), with H_d measured from the lower of the reference and the throat bottom
    furnace = config.furnace
    shift = (stock_line - max(reference, furnace.throat_height)) / math.tan(furnace.stack_angle)
    assert eq12_target(2.0, stock_line, reference, furnace) - 2.0 == pytest.approx(shift, rel=1e-12)


def test_the_path_line_target_by_hand(config):
    # L' = L r_w(h)/r_w(h_ref) = 2.0 (3 + 1.3 cot 83 deg)/3
    furnace = config.furnace
    assert path_line_target(2.0, 3.0, 1.4, furnace) == pytest.approx(2.0 * (3.0 + 1.3 * COT_83) / 3.0, rel=1e-12)
    assert path_line_target(0.0, 3.0, 1.4, furnace) == 0.0  # the axis stays on the axis
    assert path_line_target(2.0, 1.0, 1.4, furnace) == 2.0


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_every_target_gives_back_the_reference_falling_point_at_the_reference(config, name):
    falling_points = np.array([0.0, 0.61, 1.7, 2.9])
    for reference in (0.5, 1.4, 2.0, 3.5):
        assert np.array_equal(TARGETS[name](falling_points, reference, reference, config.furnace), falling_points)


def test_an_unknown_target_lists_the_valid_ones(config):
    with pytest.raises(UnknownName, match="eq12, path_line"):
        target_falling_point(2.0, 3.0, 1.4, config.furnace, "wall")


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_the_reference_stock_line_gives_back_the_nominal_angles_bit_for_bit(config, matrix, name):
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, 1.4, 1.4, target=name)
    assert np.array_equal(c.corrected_angle, nominal)
    assert c.status == ["ok"] * nominal.size and c.iterations == 0 and not c.residual.any()
    assert not c.corrected.attenuation_extrapolated.any()  # 45 deg is inside the fit, not 45.00000538 deg


def test_a_nominal_angle_of_45_deg_is_not_flagged_as_extrapolated_at_the_reference(config):
    coke = Stream.of(config.material("coke"), config.furnace, Effects())
    c = correct_angles(config.furnace, coke, np.radians([45.0, 20.0]), 1.4, 1.4)
    assert c.corrected_angle.tolist() == np.radians([45.0, 20.0]).tolist()
    assert c.corrected.attenuation_extrapolated.tolist() == [False, False]


@pytest.mark.parametrize("stock_line, name", [(h, "eq12") for h in (0.5, 2.0, 3.0, 4.0, 8.0)]
                         + [(h, "path_line") for h in (0.5, 2.0, 3.0, 4.0)])
def test_corrected_falling_points_hit_the_target(config, matrix, stock_line, name):
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, stock_line, 1.4, target=name)
    assert c.target_falling_point == pytest.approx(TARGETS[name](c.reference_falling_point, stock_line, 1.4,
                                                                 config.furnace), abs=1e-12)
    assert c.status == ["ok"] * nominal.size
    landed = free_falling_point(config.furnace, stream, c.corrected_angle, stock_line)
    assert landed == pytest.approx(c.target_falling_point, abs=1e-5)
    assert c.residual.max() < 1e-5
    assert c.converged


@pytest.mark.parametrize("stock_line", [0.5, 1.4, 3.0, 8.0])
def test_the_trajectories_made_when_first_read_are_those_of_the_corrected_angles(config, matrix, stock_line):
    """The search on floats leaves the corrected trajectories to be made from its last slides
    and flights; they equal a solve at the corrected angles, and the gears' fields equal theirs."""
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, stock_line, 1.4)
    solved = solve_trajectories(config.furnace, stream, c.corrected_angle, FlatStockLine(stock_line))
    for name in Trajectories.__dataclass_fields__:
        made, expected = getattr(c.corrected, name), getattr(solved, name)
        for field in Launch.__dataclass_fields__ if name == "launch" else [None]:
            pair = (made, expected) if field is None else (getattr(made, field), getattr(expected, field))
            np.testing.assert_allclose(*pair, rtol=0, atol=1e-12, err_msg=f"{name} {field or ''}")
    for name in ("falling_point", "wall_collision", "collision_depth", "attenuation_extrapolated"):
        np.testing.assert_array_equal(getattr(c, name), getattr(c.corrected, name))


@pytest.mark.parametrize("stock_line", [3.0, 4.0])
def test_agrees_with_an_independent_brentq_on_each_gear(config, matrix, stock_line):
    """Cross-check against scipy's Brent solver, gear by gear, on the rising branch."""
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, stock_line, 1.4)
    for i, angle in enumerate(nominal):
        one = stream.take(i)
        reference = free_falling_point(config.furnace, one, angle, 1.4)
        target = reference + (stock_line - 1.7) * COT_83  # below the 1.7 m throat
        # Called by brentq within this iteration; the defaults bind this gear's stream and target.
        root = brentq(lambda a, one=one, target=target: free_falling_point(config.furnace, one, a, stock_line) - target,
                      math.radians(17.2), math.radians(55.0), xtol=1e-12)
        assert c.corrected_angle[i] == pytest.approx(root, abs=2e-6)


def test_deeper_stock_lines_give_smaller_angles(config, matrix):
    stream, nominal = matrix
    angles = [correct_angles(config.furnace, stream, nominal, h, 1.4).corrected_angle for h in (1.0, 1.4, 3.0, 4.0)]
    for shallower, deeper in itertools.pairwise(angles):
        assert np.all(deeper < shallower)


def test_bisection_and_illinois_agree(config, matrix):
    stream, nominal = matrix
    illinois = correct_angles(config.furnace, stream, nominal, 3.0, 1.4)
    bisection = correct_angles(config.furnace, stream, nominal, 3.0, 1.4, search=RootSearch(method="bisection"))
    assert bisection.corrected_angle == pytest.approx(illinois.corrected_angle, abs=2 * RootSearch().tolerance)
    # bisection halves a 1 deg grid bracket down to 1e-4 deg: ceil(log2(1e4)) = 14 steps
    assert bisection.iterations == 14
    assert illinois.iterations < bisection.iterations


def test_an_iteration_cap_too_small_is_reported_as_not_converged(config, matrix):
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, 3.0, 1.4,
                       search=RootSearch(method="bisection", max_iterations=3))
    assert not c.converged
    assert c.iterations == 3
    assert np.all(np.isfinite(c.corrected_angle))
    assert c.residual.max() > 1e-4


def test_a_target_past_the_peak_is_unreachable_and_gets_the_peak_angle(config):
    sinter = Stream.of(config.material("sinter"), config.furnace, Effects())
    nominal = np.radians([56.0])
    c = correct_angles(config.furnace, sinter, nominal, 0.2, 1.4)
    assert c.status == ["unreachable"]
    angles = np.radians(np.linspace(40, 62, 2201))
    peak = angles[np.nanargmax(free_falling_point(config.furnace, sinter, angles, 0.2))]
    assert c.corrected_angle[0] == pytest.approx(peak, abs=math.radians(0.02))


def test_a_nominal_angle_past_the_peak_is_flagged(config):
    sinter = Stream.of(config.material("sinter"), config.furnace, Effects())
    c = correct_angles(config.furnace, sinter, np.radians([61.0]), 1.4, 1.4)
    assert c.status == ["nominal_past_peak"]
    assert c.corrected_angle[0] < math.radians(57.0)
    assert c.corrected.free_falling_point[0] == pytest.approx(c.reference_falling_point[0], abs=1e-5)


def test_a_nominal_angle_just_below_the_stall_edge_is_past_the_peak(config):
    """Within 0.01 deg of the stall the step past the nominal angle stalls: the step back decides."""
    ore = Stream.of(config.material("ore"), config.furnace, Effects())
    lo, hi = math.radians(60.0), math.radians(70.0)  # falling point at lo, a stall at hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.isfinite(free_falling_point(config.furnace, ore, mid, 1.4)) else (lo, mid)
    nominal = np.array([lo - math.radians(0.002), lo - math.radians(0.05)])
    c = correct_angles(config.furnace, ore, nominal, 1.4, 1.4)
    table = correct_angles_table(config.furnace, ore, nominal, [1.4], 1.4)
    assert c.status == ["nominal_past_peak"] * 2 == table.status[0]
    assert np.all(c.corrected_angle < math.radians(57.0))
    assert c.corrected.free_falling_point == pytest.approx(c.reference_falling_point, abs=1e-5)


def test_a_stalling_nominal_angle_has_no_correction(config):
    sinter = Stream.of(config.material("sinter"), config.furnace, Effects())
    c = correct_angles(config.furnace, sinter, np.radians([40.0, 70.0]), 3.0, 1.4)
    assert c.status == ["ok", "stalled"]
    assert np.isnan(c.corrected_angle[1]) and np.isfinite(c.corrected_angle[0])


def test_a_buried_tip_at_the_measured_stock_line_is_a_status(config, matrix):
    # At -1 m the tip is buried for every angle below ~65 deg, and every angle above stalls.
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, -1.0, 1.4)
    assert set(c.status) == {"tip_buried"}
    assert np.all(np.isnan(c.corrected_angle))


@pytest.mark.parametrize("stock_line", [float("nan"), float("inf"), -3.0, 14.5])
def test_stock_lines_outside_the_furnace_are_refused(config, matrix, stock_line):
    stream, nominal = matrix
    with pytest.raises(InvalidInput) as caught:
        correct_angles(config.furnace, stream, nominal, stock_line, 1.4)
    assert caught.value.field == "stock_line"


@pytest.mark.parametrize(("nominal", "stock_line", "field", "reason"), [
    ([], 3.0, "nominal_angle", "at least one"),
    (np.array([], dtype=float), 3.0, "nominal_angle", "at least one"),
    (np.radians([[42.0, 35.0]]), 3.0, "nominal_angle", "not of shape"),
    (np.radians([42.0, 35.0, 30.0]), 3.0, "stream", "2 entries for 3 gears"),
    (np.radians([42.0, 35.0]), np.array([3.0]), "stock_line", "correct_angles_table takes many"),
], ids=["empty-list", "empty-array", "two-dimensional", "more-gears-than-stream", "array-stock-line"])
def test_shapes_a_correction_cannot_take_are_refused_naming_the_argument(config, nominal, stock_line, field, reason):
    two = Stream.of([config.material("ore"), config.material("coke")], config.furnace, Effects())
    with pytest.raises(InvalidInput, match=reason) as caught:
        correct_angles(config.furnace, two, nominal, stock_line, 1.4)
    assert caught.value.field == field


def test_a_table_of_no_gears_is_refused(config):
    sinter = Stream.of(config.material("sinter"), config.furnace, Effects())
    with pytest.raises(InvalidInput, match="at least one") as caught:
        correct_angles_table(config.furnace, sinter, [], [2.0, 3.0], 1.4)
    assert caught.value.field == "nominal_angle"


def test_numpy_numbers_are_taken_as_settings_and_bools_are_not(config, matrix):
    stream, nominal = matrix
    search = RootSearch(tolerance=np.float32(1e-6), max_iterations=np.int64(50))
    c = correct_angles(config.furnace, stream, nominal, 3.0, 1.4, search=search)
    assert c.corrected_angle == pytest.approx(correct_angles(config.furnace, stream, nominal, 3.0, 1.4).corrected_angle,
                                              abs=1e-5)
    assert Effects(attenuation="constant", constant_k=np.float32(0.8)).constant_k == pytest.approx(0.8)
    with pytest.raises(InvalidInput, match="must be an integer") as caught:
        RootSearch(max_iterations=True)
    assert caught.value.field == "numerics.max_iterations"


def test_an_unknown_root_method_lists_the_valid_ones():
    with pytest.raises(UnknownName, match="bisection, illinois"):
        RootSearch(method="newton")


@pytest.mark.parametrize("stock_line", [0.5, 1.4, 3.0, 6.0])
def test_a_gear_below_the_contact_angle_falls_down_the_axis_and_keeps_its_angle(config, stock_line):
    coke = Stream.of(config.material("coke"), config.furnace, Effects())
    nominal = np.radians([10.0, 34.0])
    c = correct_angles(config.furnace, coke, nominal, stock_line, 1.4)
    assert c.status[0] == "axis_fall"
    assert c.corrected_angle[0] == nominal[0]
    assert (c.corrected.falling_point[0], c.target_falling_point[0], c.residual[0]) == (0.0, 0.0, 0.0)
    assert c.status[1] == "ok" and np.isfinite(c.corrected_angle[1])


def test_a_corrected_angle_beyond_the_tilt_range_is_held_at_the_limit(config):
    coke = Stream.of(config.material("coke"), config.furnace, Effects())
    free = correct_angles(config.furnace, coke, np.radians([41.0, 30.0]), 0.3, 1.4)
    assert free.corrected_angle[0] > math.radians(44.0)
    held = correct_angles(config.furnace, coke, np.radians([41.0, 30.0]), 0.3, 1.4,
                          tilt_range=(0.0, math.radians(44.0)))
    assert held.status == ["at_tilt_limit", "ok"]
    assert held.corrected_angle[0] == math.radians(44.0) and held.corrected_angle[1] == free.corrected_angle[1]
    reached = free_falling_point(config.furnace, coke, math.radians(44.0), 0.3)
    assert held.corrected.falling_point[0] == pytest.approx(reached, abs=1e-12)
    assert held.residual[0] == pytest.approx(held.target_falling_point[0] - reached, abs=1e-12)


def test_a_path_line_target_inside_the_jump_past_the_contact_angle_is_unreachable(config):
    # at 8 m the shortest flight that meets the chute lands beyond L r_w(h)/r_w(h_ref) of a 25 deg coke gear
    coke = Stream.of(config.material("coke"), config.furnace, Effects())
    c = correct_angles(config.furnace, coke, np.radians([25.0]), 8.0, 1.4, target="path_line")
    assert c.status == ["unreachable"]
    assert c.corrected_angle[0] == pytest.approx(config.furnace.chute.contact_angle, abs=1e-5)
    assert c.corrected.falling_point[0] > c.target_falling_point[0]


def test_a_surface_correction_lands_on_the_bed_at_the_flat_target(config):
    """With landing: surface and a bed, each corrected stream meets the bed's surface at the target
    computed from the flat reference falling point."""
    from burden.model import BurdenChain, Scene
    from burden.model.landing import BurdenSurface
    from burden.model.landing import FlatStockLine as Flat
    from burden.model.trajectory import solve_trajectories

    bed = BurdenChain(config, Scene.build(outputs=("profile",))).run(3.0).bed
    chain = BurdenChain(config, Scene.build(effects={"landing": "surface"}, outputs=("angles", "trajectories"),
                                            correction="path_line"))
    flat = BurdenChain(config, Scene.build(outputs=("angles",), correction="path_line")).run(3.0)
    result = chain.run(3.0, bed=bed)
    from burden.model.descent import descend_to_stock_line

    surface: BurdenSurface = descend_to_stock_line(bed, config.furnace, 3.0)[0].surface(config.furnace)
    rows = config.matrix.rows()
    stream = Stream.of([config.material(m) for m, _ in rows], config.furnace, Effects())
    angles = np.array([a.corrected_angle for a in result.angles])
    landed = solve_trajectories(config.furnace, stream, angles, surface).free_falling_point
    assert landed == pytest.approx([a.target_falling_point for a in result.angles], abs=1e-4)
    assert [a.target_falling_point for a in result.angles] == [a.target_falling_point for a in flat.angles]
    assert not np.allclose(angles, [a.corrected_angle for a in flat.angles], atol=1e-3)
    # the streams are drawn down to the surface they land on, not to the flat stock line
    ends = np.array([p.depth[-1] for p in result.trajectories])
    assert ends == pytest.approx(surface.depth_at(np.array([p.radius[-1] for p in result.trajectories])), abs=1e-6)
    assert Flat(3.0).depth == 3.0
