"""The fast paths give the answers of the general ones (docs/speed.md).

- the scalar root search of the correction (grid scanned only up to each target) against the
  vectorised search on the whole grid;
- the caches of reference falling points and grid launches: a hit equals a miss;
- ``correct_angles_table`` against single ``correct_angles`` calls;
- the equations on Python floats (``xp=SCALAR_MATH``) against the same equations on arrays;
- heaps and charges against values recorded with release 5d862a8.
"""

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from burden.model import BurdenChain, Scene, correction
from burden.model.charging import lay_batch
from burden.model.correction import CACHE_SIZE, RootSearch, correct_angles, correct_angles_table
from burden.model.descent import flat_bed
from burden.model.effects import Effects
from burden.model.errors import InvalidInput
from burden.model.furnace import chute_geometry
from burden.model.landing import SCALAR_MATH
from burden.model.profile import lay_heap
from burden.model.trajectory import Stream, free_falling_point
from tests.paper import CONFIG

FURNACE = CONFIG.furnace
STOCK_LINES = np.round(np.arange(0.5, 8.0001, 0.25), 6)
# Every gear status: no chute contact, ok, unreachable at shallow stock lines, past the peak,
# stalled; 52 and 61 deg collide with the wall below 1.5 m.
HARD_ANGLES = np.radians([10.0, 25.0, 42.0, 52.0, 56.0, 61.0, 70.0])


@pytest.fixture(scope="module")
def matrix():
    rows = CONFIG.matrix.rows()
    stream = Stream.of([CONFIG.material(m) for m, _ in rows], FURNACE, Effects())
    return stream, np.array([g.chute_angle for _, g in rows])


@pytest.fixture(scope="module")
def sinter():
    return Stream.of(CONFIG.material("sinter"), FURNACE, Effects())


def test_the_scan_stops_at_the_first_point_at_or_above_the_goal():
    nan = math.nan
    assert correction._scan_rising_branch([nan, 1.0, 2.0, 3.0, 2.5], 2.5) == (1, 3)
    assert correction._scan_rising_branch([nan, 1.0, 2.0, 3.0, 2.5], 0.5) == (1, 1)
    assert correction._scan_rising_branch([nan, 1.0, 2.0, 3.0, 2.5], 3.5) is None  # the branch ends at 3.0
    assert correction._scan_rising_branch([nan, 1.0, 1.0, 3.0], 2.0) is None  # not strictly rising
    assert correction._scan_rising_branch([nan, nan], 1.0) is None


@pytest.mark.parametrize("method", ["illinois", "bisection"])
def test_the_scalar_search_equals_the_search_on_the_whole_grid(matrix, method):
    stream, nominal = matrix
    search = RootSearch(method=method)
    setup = correction._setup(FURNACE, tuple(stream.rows()), tuple(nominal.tolist()), 1.4, Effects(),
                              search.grid_step, 1e-8)
    for h, name in ((h, name) for h in STOCK_LINES for name in correction.TARGETS):
        target = correction.target_falling_point(setup.reference.falling_point, h, 1.4, FURNACE, name)
        if name == "path_line" and h > 4.25:
            continue  # the 25 deg coke gear's target lies below its branch (test_correction.py)
        lean = correction._scalar_roots(FURNACE, setup, target.tolist(), h == 1.4, h, Effects(), search, 1e-8)
        assert lean is not None, (h, name)
        known = setup.reference.kept_at_reference if h == 1.4 else setup.reference.kept
        full = correction._flat_roots(FURNACE, stream, setup, target[None, :], known[None, :], np.array([h]),
                                      Effects(), search, 1e-8)
        scalar = lean.roots()
        assert scalar.angle == pytest.approx(full.angle, abs=1e-12, rel=0)
        assert scalar.residual == pytest.approx(full.residual, abs=1e-12, rel=0)
        assert scalar.iterations.tolist() == full.iterations.tolist()
        assert scalar.unconverged.tolist() == full.unconverged.tolist()


def test_the_scalar_search_hands_over_targets_off_the_rising_branch(sinter):
    # At 0.2 m the 56 deg gear's target lies past the peak: the vectorised search answers it.
    setup = correction._setup(FURNACE, tuple(sinter.broadcast(1).rows()), (math.radians(56.0),), 1.4, Effects(),
                              RootSearch().grid_step, 1e-8)
    assert correction._scalar_roots(FURNACE, setup, [10.0], False, 0.2, Effects(), RootSearch(), 1e-8) is None
    assert correct_angles(FURNACE, sinter, np.radians([56.0]), 0.2, 1.4).status == ["unreachable"]


def test_a_cache_hit_equals_a_miss(matrix):
    stream, nominal = matrix
    for cache in (correction._setup, correction._reference, correction._grid_launches):
        cache.cache_clear()
    missed = correct_angles(FURNACE, stream, nominal, 3.0, 1.4)
    hit = correct_angles(FURNACE, stream, nominal, 3.0, 1.4)
    assert correction._setup.cache_info().hits == 1 and correction._reference.cache_info().misses == 1
    for field in ("corrected_angle", "reference_falling_point", "target_falling_point", "residual", "status_code"):
        np.testing.assert_array_equal(getattr(hit, field), getattr(missed, field))
    np.testing.assert_array_equal(hit.corrected.falling_point, missed.corrected.falling_point)


def test_the_caches_are_bounded_and_read_only(matrix):
    stream, nominal = matrix
    for cache in (correction._setup, correction._reference, correction._grid_launches):
        assert cache.cache_info().maxsize == CACHE_SIZE
    c = correct_angles(FURNACE, stream, nominal, 3.0, 1.4)
    with pytest.raises(ValueError):
        c.reference_falling_point[0] = 0.0


def test_another_furnace_or_matrix_is_not_served_from_the_cache(matrix):
    stream, nominal = matrix
    before = correct_angles(FURNACE, stream, nominal, 3.0, 1.4)
    shorter = replace(FURNACE, chute=replace(FURNACE.chute, length=2.5))
    after = correct_angles(shorter, stream, nominal, 3.0, 1.4)
    np.testing.assert_array_equal(after.reference_falling_point, free_falling_point(shorter, stream, nominal, 1.4))
    assert np.all(after.reference_falling_point < before.reference_falling_point)
    moved = nominal + 0.01
    np.testing.assert_array_equal(correct_angles(FURNACE, stream, moved, 3.0, 1.4).reference_falling_point,
                                  free_falling_point(FURNACE, stream, moved, 1.4))


CORRECTION_ARRAYS = ("nominal_angle", "corrected_angle", "reference_falling_point", "target_falling_point",
                     "status_code", "residual", "reference_status_code", "falling_point", "wall_collision",
                     "collision_depth", "attenuation_extrapolated")


@pytest.mark.parametrize("stock_line", [1.4, 3.0, 6.0])
def test_the_corrections_of_the_search_on_floats_are_those_of_the_vectorised_search(matrix, stock_line, monkeypatch):
    """Made from Python lists, their arrays made when first read: the same dtypes and values as the
    arrays of the vectorised path, and ``values`` gives their ``tolist``."""
    stream, nominal = matrix
    lean = correct_angles(FURNACE, stream, nominal, stock_line, 1.4)
    assert "_columns" in vars(lean)  # the search on floats answered
    read = {name: lean.values(name) for name in CORRECTION_ARRAYS}  # before any array is made
    monkeypatch.setattr(correction, "_lean_roots", lambda *args: None)
    full = correct_angles(FURNACE, stream, nominal, stock_line, 1.4)
    for name in CORRECTION_ARRAYS:
        array, expected = getattr(lean, name), getattr(full, name)
        assert isinstance(array, np.ndarray) and array.dtype == expected.dtype and array.shape == expected.shape, name
        np.testing.assert_allclose(array, expected, rtol=0, atol=1e-12)
        assert list(read[name]) == array.tolist() or np.allclose(read[name], array, rtol=0, atol=0, equal_nan=True)
        assert getattr(lean, name) is array  # made once
    assert lean.status == full.status and (lean.iterations, lean.converged) == (full.iterations, full.converged)
    with pytest.raises(AttributeError):
        lean.no_such_field  # noqa: B018


def assert_table_equals_single_calls(table, stream, nominal, stock_lines, degrees=1e-9, metres=1e-12, **kwargs):
    for i, h in enumerate(stock_lines):
        single = correct_angles(FURNACE, stream, nominal, h, 1.4, **kwargs)
        assert table.status[i] == single.status, h
        np.testing.assert_allclose(table.corrected_angle[i], single.corrected_angle, rtol=0, atol=math.radians(degrees))
        np.testing.assert_allclose(table.target_falling_point[i], single.target_falling_point, rtol=0, atol=metres)
        np.testing.assert_allclose(table.residual[i], single.residual, rtol=0, atol=metres)
        assert table.iterations[i] == single.iterations and table.converged[i] == single.converged


def test_the_table_equals_single_calls_for_the_paper_matrix(matrix):
    stream, nominal = matrix
    table = correct_angles_table(FURNACE, stream, nominal, STOCK_LINES, 1.4)
    assert table.corrected_angle.shape == (STOCK_LINES.size, nominal.size)
    assert_table_equals_single_calls(table, stream, nominal, STOCK_LINES)


def test_the_table_equals_single_calls_in_every_hard_case(sinter):
    table = correct_angles_table(FURNACE, sinter, HARD_ANGLES, STOCK_LINES, 1.4)
    seen = {s for row in table.status for s in row}
    assert seen == {"axis_fall", "ok", "unreachable", "nominal_past_peak", "stalled"}
    walls = [correct_angles(FURNACE, sinter, HARD_ANGLES, h, 1.4).corrected.wall_collision.any() for h in (1.5, 3.0)]
    assert all(walls)
    assert_table_equals_single_calls(table, sinter, HARD_ANGLES, STOCK_LINES)


@pytest.mark.parametrize("kwargs", [{"search": RootSearch(method="bisection")},
                                    {"effects": Effects(chute_rotation="physical")}], ids=["bisection", "physical"])
def test_the_table_equals_single_calls_with_other_settings(matrix, kwargs):
    stream, nominal = matrix
    stock_lines = np.array([0.8, 2.0, 4.5, 7.5])
    table = correct_angles_table(FURNACE, stream, nominal, stock_lines, 1.4, **kwargs)
    assert_table_equals_single_calls(table, stream, nominal, stock_lines, **kwargs)


def test_the_table_equals_single_calls_with_the_integrated_chute_motion(matrix):
    """The integrator's steps depend on every stream it integrates at once (its error norm is
    taken over all of them), so a table and single calls differ within ``ode_rtol = 1e-8``."""
    stream, nominal = matrix
    stock_lines = np.array([0.8, 2.0, 4.5, 7.5])
    table = correct_angles_table(FURNACE, stream, nominal, stock_lines, 1.4, effects=Effects(coriolis=True))
    assert_table_equals_single_calls(table, stream, nominal, stock_lines, degrees=1e-6, metres=1e-8,
                                     effects=Effects(coriolis=True))


def test_the_reference_row_of_the_table_gives_back_the_nominal_angles(matrix):
    stream, nominal = matrix
    table = correct_angles_table(FURNACE, stream, nominal, [1.4], 1.4)
    assert table.corrected_angle[0] == pytest.approx(nominal, abs=RootSearch().tolerance)


@pytest.mark.parametrize("stock_lines", [[], [3.0, float("nan")], [[3.0]], [14.5]])
def test_the_table_refuses_stock_lines_outside_the_furnace(matrix, stock_lines):
    stream, nominal = matrix
    with pytest.raises(InvalidInput) as caught:
        correct_angles_table(FURNACE, stream, nominal, stock_lines, 1.4)
    assert caught.value.field == "stock_lines"


def test_the_equations_on_floats_equal_the_equations_on_arrays(matrix):
    stream, _ = matrix
    angles = np.radians(np.linspace(17.2, 64.0, 40))
    for row in stream.rows()[::5]:
        one = Stream(*row)
        for checked in (True, False):
            on_arrays = free_falling_point(FURNACE, one, angles, 3.0, checked=checked)
            on_floats = [free_falling_point(FURNACE, one, a, 3.0, Effects(), 1e-8, checked, SCALAR_MATH)
                         for a in angles.tolist()]
            np.testing.assert_allclose(on_floats, on_arrays, rtol=1e-14, atol=0)


def test_chute_geometry_on_floats_and_arrays():
    # l_beta = l - e/tan(alpha); at 30 deg 2.6 - 0.8 sqrt(3); a vertical chute is missed (radius 0)
    chute = FURNACE.chute
    sin, cos = math.sin(math.radians(30)), math.cos(math.radians(30))
    l_beta, radius, depth = chute_geometry(chute, sin, cos)
    assert l_beta == pytest.approx(2.6 - 0.8 * math.sqrt(3), rel=1e-14) and radius == pytest.approx(l_beta / 2)
    arrays = chute_geometry(chute, np.array([0.0, sin]), np.array([1.0, cos]))
    assert arrays[1].tolist() == [0.0, radius] and arrays[2][1] == depth


# lay_heap with release 5d862a8 on z = 2.5 + 0.3 sin(9 rho) (121 nodes), one heap after another:
# (falling point [m], volume [m^3], phi_in, phi_out [deg]) -> (apex depth [m], iterations, sum of depths [m]).
RECORDED_HEAPS = [
    ((1.5, 1.4, 28, 32), (2.085869013165749, 5, 301.14911187848605)),
    ((0.0, 2.0, 28, 32), (1.5088861366547546, 4, 271.11847040260614)),
    ((2.9, 3.0, 32, 36), (2.3842479346249204, 4, 264.64714973263534)),
    ((3.3, 5.0, 28, 33), (1.8642645865155718, 5, 253.07753152761626)),
    ((0.4, 1e-6, 30, 30), (1.7951090260709894, 8, 253.07752623697704)),
    ((2.0, 500.0, 28, 35), (-15.830100106135024, 2, -1858.0193943444592)),
]


RELEASE_FURNACE = replace(FURNACE, throat_height=1.4)
"""The default furnace of release 5d862a8, whose throat ended at the 1.4 m stock line."""


def test_heaps_are_those_of_the_previous_release():
    rho = np.linspace(0, 1, 121)
    z = 2.5 + 0.3 * np.sin(9 * rho)
    W = RELEASE_FURNACE.volume_above(z)
    for (r_f, volume, inner, outer), (apex, iterations, total) in RECORDED_HEAPS:
        heap = lay_heap(RELEASE_FURNACE, W, z, volume, r_f, math.radians(inner), math.radians(outer))
        assert heap.apex_depth == pytest.approx(apex, abs=1e-12, rel=0)
        assert heap.iterations == iterations
        assert float(np.sum(heap.depth)) == pytest.approx(total, abs=121e-12, rel=0)
        W, z = heap.volume_coordinate, heap.depth


def test_a_charge_on_a_warmed_bed_is_that_of_the_previous_release():
    """``run(3.0, bed=run(3.0).bed)``: apex of each heap [m] and the sum of the surface depths [m].

    Within the correction's tolerance, not bit for bit: the Illinois search now starts from
    inverse cubic interpolation, so the corrected angles moved by up to 1e-4 deg (the root
    search's tolerance) and the falling points by up to 1e-5 m. The charge on given falling
    points is still that of the previous release to 1e-12 m (the next test).
    """
    recorded = [2.5966355171176723, 2.3807395030665326, 2.203227606070711, 2.0834331937286192, 2.041281567604555,
                1.9200029921453026, 2.5925043960134855, 2.317758802777492, 2.104894785626187, 1.9164482917865644,
                1.7975783067536646]
    chain = BurdenChain(replace(CONFIG, furnace=RELEASE_FURNACE), Scene.build(outputs=("angles", "profile")))
    result = chain.run(3.0, bed=chain.run(3.0).bed)
    apexes = [ring.apex_depth for batch in result.profile.batches for ring in batch.rings]
    assert apexes == pytest.approx(recorded, abs=1e-5, rel=0)
    assert float(np.sum(RELEASE_FURNACE.depth_of_volume(result.bed.top))) == pytest.approx(266.7039730081507,
                                                                                           abs=121e-5)


# lay_batch with release 5d862a8 on flat_bed(furnace, 2.2 m, 120 cells), the paper's nominal angles and
# these falling points [m], coke then ore at each stock line, memory depth 3 m: each heap's apex [m],
# the sum of the surface depths after each batch [m], the sum of the kept base [m^3], the dropped volumes.
BATCH_FALLING_POINTS = {"coke": [2.62, 2.41, 2.2, 1.93, 1.55, 1.02], "ore": [2.6, 2.38, 2.18, 1.9, 1.5]}
RECORDED_APEXES = [
    2.640667979973778, 2.471647263784073, 2.325314870363968, 2.200288057009528, 2.176225994637237,
    2.053134103371548, 2.6207888826815195, 2.3188879708120775, 2.103917267115932, 1.9011868505338123,
    1.781661757567569, 2.151810639476566, 1.8859169532582218, 1.6683204945963483, 1.4856206024359095,
    1.479365565887935, 1.357526650162019, 2.0865780387702366, 1.7782856925393817, 1.5625616105264828,
    1.3629728739742861, 1.243413717491381, 3.171741517955142, 2.929746330123104, 2.733390430433212,
    2.5877496649012257, 2.5814997224113414, 2.4598067138948827, 3.1489690336962, 2.8474369722108923,
    2.6332233226664896, 2.4295287580063945, 2.3099249736665657, 2.6717261772253935, 2.4099701060324357,
    2.192150806137878, 2.002879887859639, 1.9966618280588415, 1.874918294273942, 2.6176043478920676,
    2.3096998370590383, 2.0938174328695602, 1.8908790739342427, 1.7713454543688187
]
RECORDED_SURFACE_SUMS = [
    291.51040350985113, 263.33233902097675, 206.10700317102558, 197.02840621174752, 341.70926234816386,
    328.467732647663, 270.2111222675497, 262.0617424571259
]
RECORDED_BASE_SUM, RECORDED_DROPPED = 14084.995791709078, {'ore': 39.999996612206886, 'coke': 49.811316058763374}


def test_batches_on_given_falling_points_are_those_of_the_previous_release():
    """The charge alone (descent to each stock line, the heaps, the trim), on given falling points."""
    bed, apexes, sums = flat_bed(RELEASE_FURNACE, 2.2, 120), [], []
    for stock_line in (3.0, 2.5, 3.5, 3.0):
        for material in CONFIG.matrix.sequence:
            gears = CONFIG.matrix.gears[material]
            aim = np.repeat(BATCH_FALLING_POINTS[material], [g.rings for g in gears])
            bed, record = lay_batch(RELEASE_FURNACE, bed, CONFIG.material(material), gears,
                                    np.array([g.chute_angle for g in gears]), CONFIG.batch_mass[material], aim,
                                    stock_line, 3.0, 1e-6)
            apexes += [r.apex_depth for r in record.rings]
            sums.append(float(np.sum(RELEASE_FURNACE.depth_of_volume(bed.top))))
    assert apexes == pytest.approx(RECORDED_APEXES, abs=1e-12, rel=0)
    assert sums == pytest.approx(RECORDED_SURFACE_SUMS, abs=121e-12, rel=0)
    assert bed.dropped_layers == 5 and float(np.sum(bed.base)) == pytest.approx(RECORDED_BASE_SUM, rel=1e-13)
    assert bed.dropped_volume == pytest.approx(RECORDED_DROPPED, rel=1e-13)


def test_a_domain_error_on_floats_hands_the_search_to_the_vectorised_path(matrix, monkeypatch):
    stream, nominal = matrix
    expected = correct_angles(FURNACE, stream, nominal, 3.0, 1.4)

    def negative_root(*args):
        raise ValueError("math domain error")

    monkeypatch.setattr(correction, "_scalar_roots", negative_root)
    fallback = correct_angles(FURNACE, stream, nominal, 3.0, 1.4)
    np.testing.assert_allclose(fallback.corrected_angle, expected.corrected_angle, rtol=0, atol=1e-12)
    assert fallback.status == expected.status and fallback.iterations == expected.iterations


def test_the_correction_without_coriolis_never_imports_the_integrator():
    code = ("import sys, numpy as np; from burden.model import default_furnace; "
            "from burden.model.correction import correct_angles, correct_angles_table; "
            "from burden.model.trajectory import Stream; from burden.model.effects import Effects; "
            "c = default_furnace(); s = Stream.of(c.material('coke'), c.furnace, Effects()); "
            "correct_angles(c.furnace, s, np.radians([40.0]), 3.0, 1.4); "
            "correct_angles_table(c.furnace, s, np.radians([40.0]), [2.0, 3.0], 1.4); "
            "assert 'scipy.integrate' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("stock_line", [1.0, 1.4, 1.5, 2.0, 3.0, 5.0])
def test_the_lean_path_equals_the_table_near_the_peak_and_beyond_the_wall(sinter, stock_line):
    """Nominal angles up to the falling point's peak, whose targets lie near the end of the rising
    branch and whose streams may hit the wall: the lean path must bracket on the branch itself."""
    nominal = np.radians(np.arange(20.0, 63.0, 1.5))
    stream = sinter.broadcast(nominal.size)
    table = correct_angles_table(FURNACE, stream, nominal, [stock_line], 1.4)
    single = correct_angles(FURNACE, stream, nominal, stock_line, 1.4)
    np.testing.assert_allclose(single.corrected_angle, table.corrected_angle[0], atol=1e-12, rtol=0)
    assert single.status == table.status[0]
