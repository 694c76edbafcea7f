"""The chain runs only the stages the outputs need and reports each one (docs/model.md, "Scenes: effects and
outputs")."""

import re

import numpy as np
import pytest

from burden.model import BurdenChain, Scene, load_furnace
from burden.model.charging import ChargingMatrix, Gear
from burden.model.descent import BurdenBed, flat_bed
from burden.model.errors import InvalidInput, InvalidInputs, PhysicallyImpossible, UnknownName
from burden.model.furnace import tip_position
from tests.paper import CONFIG, FURNACE, furnace_file


def chain(*outputs, **numerics):
    return BurdenChain(CONFIG, Scene.build("improved", {}, outputs, numerics))


def dump(c, material, bed, stock_line=2.0):
    """One dump as the service makes it: one batch of one material on the current bed."""
    matrix = ChargingMatrix({material: CONFIG.matrix.gears[material]}, (material,))
    return c.run(stock_line, matrix=matrix, batches=[(material, CONFIG.batch_mass[material])], bed=bed)


def test_angles_alone_never_reach_the_profile_model(tmp_path):
    # a gear that stalls on the chute cannot be charged; asking for angles only must not try to charge it
    steep = load_furnace(furnace_file(tmp_path / "f.toml",
                                       ("tilt_range_deg = [0.0, 50.0]", "tilt_range_deg = [0.0, 75.0]")))
    matrix = ChargingMatrix({"ore": (Gear(9, np.radians(70.0), 2),), "coke": CONFIG.matrix.gears["coke"]})
    result = BurdenChain(steep, Scene.build(outputs=("angles",))).run(2.0, matrix=matrix)
    assert [s.name for s in result.diagnostics.stages] == ["correction"]
    assert result.bed is None and result.profile is None and result.layers is None
    with pytest.raises(PhysicallyImpossible) as caught:
        BurdenChain(steep, Scene.build(outputs=("profile",))).run(2.0, matrix=matrix)
    assert caught.value.field == "matrix.ore.gear_9" and "stalled" in caught.value.reason


@pytest.mark.parametrize("outputs, stages", [
    (("profile",), ["correction", "charge"]),
    (("ratio_profile",), ["correction", "charge", "ratio"]),
    (("layers",), ["correction", "charge", "layers"]),
    (("angles", "trajectories", "profile", "ratio_profile", "layers"),
     ["correction", "charge", "trajectories", "ratio", "layers"]),
])
def test_each_stage_reports_its_time_tolerances_and_residuals(outputs, stages):
    result = chain(*outputs).run(3.0)
    records = {s.name: s for s in result.diagnostics.stages}
    assert list(records) == stages
    assert all(s.seconds > 0 for s in records.values())
    charge = records["charge"]
    assert charge.tolerances["volume_tolerance"] == 1e-6 and charge.tolerances["grid_cells"] == 120
    assert charge.tolerances["warmup_charges"] == 2
    assert 0 <= charge.residuals["max_volume_residual"] <= 1e-6
    assert charge.residuals["descent_m3"] > 0 and charge.residuals["stock_line_shortfall_m"] == 0
    if "ratio" in records:
        assert records["ratio"].tolerances["min_coke_thickness_m"] == 0.01


def test_only_the_outputs_asked_for_are_returned():
    result = chain("ratio_profile").run(3.0)
    assert result.ratio_profile is not None and result.bed is not None
    assert result.profile is None and result.layers is None and result.trajectories is None
    assert chain("layers").run(3.0).ratio_profile is None


def test_a_dump_charges_one_batch_on_the_bed_given():
    c = chain("angles", "ratio_profile", "layers")
    bed = flat_bed(FURNACE, 2.0, 60)
    after_coke = dump(c, "coke", bed)
    assert after_coke.ratio_profile is None
    assert after_coke.bed.kinds == ("coke",)
    charge = after_coke.diagnostics.stages[1]
    assert charge.tolerances["warmup_charges"] == 0 and charge.tolerances["grid_cells"] == 60
    after_ore = dump(c, "ore", after_coke.bed)
    assert after_ore.bed.kinds == ("coke", "ore")
    assert after_ore.ratio_profile.ore_material == "ore" and after_ore.layers.kinds == ("coke", "ore")
    assert [a.material for a in after_ore.angles] == ["ore"] * 5


def test_the_same_bed_gives_the_same_answer_twice():
    c = chain("ratio_profile")
    bed = dump(c, "coke", flat_bed(FURNACE, 2.0, 60)).bed
    snapshot = bed.to_dict()
    first, second = dump(c, "ore", bed), dump(c, "ore", BurdenBed.from_dict(snapshot))
    assert np.array_equal(first.bed.tops, second.bed.tops)
    assert bed.to_dict() == snapshot


def test_a_surface_below_the_stock_line_is_charged_where_it_is_and_reported():
    c = chain("profile")
    result = dump(c, "coke", flat_bed(FURNACE, 3.0, 60), stock_line=2.5)
    charge = result.diagnostics.stages[1]
    assert charge.residuals["stock_line_shortfall_m"] == pytest.approx(0.5)
    assert charge.residuals["descent_m3"] == 0
    assert result.profile.batches[0].descent.shortfall == pytest.approx(0.5)


def test_an_ore_first_sequence_reports_the_coke_on_ore_charge():
    matrix = ChargingMatrix(CONFIG.matrix.gears, ("ore", "coke"))
    result = chain("ratio_profile", "profile").run(2.0, matrix=matrix)
    assert [b.material for b in result.profile.batches] == ["ore", "coke"]
    assert result.bed.kinds[-2:] == ("ore", "coke") and result.ratio_profile is not None


@pytest.mark.parametrize("batches, error, field", [
    ([("slag", 1000.0)], UnknownName, "batches[0].material"),
    ([("ore", 0.0)], InvalidInput, "batches[0].mass"),
    ([("ore", float("nan"))], InvalidInput, "batches[0].mass"),
    ([], InvalidInput, "batches"),
])
def test_bad_batches_are_refused(batches, error, field):
    with pytest.raises(error) as caught:
        chain("profile").run(2.0, batches=batches)
    assert caught.value.field == field


def test_a_matrix_without_batch_masses_needs_batches():
    matrix = ChargingMatrix({"sinter": CONFIG.matrix.gears["ore"]}, ("sinter",))
    with pytest.raises(InvalidInput, match="sinter"):
        chain("profile").run(2.0, matrix=matrix)
    result = chain("profile").run(2.0, matrix=matrix, batches=[("sinter", 30000.0)])
    assert result.profile.batches[0].volume == pytest.approx(30000.0 / 1800.0)


def test_numerics_change_the_grid_and_warmup():
    result = chain("profile", grid_cells=40, warmup_charges=0, volume_tolerance=1e-9).run(2.0)
    assert result.bed.cells == 40 and result.profile.warmup_charges == 0
    assert result.profile.max_residual <= 1e-9


@pytest.mark.parametrize("numerics, field", [
    ({"grid_cells": 2}, "numerics.grid_cells"),
    ({"grid_cells": 12.5}, "numerics.grid_cells"),
    ({"volume_tolerance": 0.0}, "numerics.volume_tolerance"),
    ({"warmup_charges": -1}, "numerics.warmup_charges"),
    ({"min_coke_thickness": float("nan")}, "numerics.min_coke_thickness"),
])
def test_profile_numerics_out_of_range_are_refused_when_the_scene_is_built(numerics, field):
    with pytest.raises(InvalidInput) as caught:
        Scene.build(outputs=("profile",), numerics=numerics)
    assert caught.value.field == field


def test_a_batch_of_a_material_the_matrix_does_not_charge_is_refused():
    matrix = ChargingMatrix({"ore": CONFIG.matrix.gears["ore"]}, ("ore",))
    with pytest.raises(UnknownName) as caught:
        chain("profile").run(2.0, matrix=matrix, batches=[("coke", 8800.0)])
    assert caught.value.field == "batches[0].material" and "ore" in caught.value.reason


def test_surface_landing_at_the_specified_stock_line_buries_the_chute_tip():
    """At 1.4 m the heaps landing on the rising surface pile up over the chute tip (docs/profile.md)."""
    chain = BurdenChain(CONFIG, Scene.build(effects={"landing": "surface"}, outputs=("profile",),
                                                       numerics={"warmup_charges": 0}))
    with pytest.raises(PhysicallyImpossible, match="tip_buried; the burden surface under the chute tip") as caught:
        chain.run(1.4)
    assert caught.value.field.startswith("matrix.")


def test_a_buried_tip_of_a_chute_the_stream_misses_names_the_tips_depth_not_the_valves():
    """At 2 deg the stream misses the chute and falls from the throttle valve; the refusal gave the
    valve's -7.00 m as the tip's depth, which lies above the burden it said buried the tip."""
    matrix = CONFIG.matrix.with_gears({"ore": (Gear(9, np.radians(2.0), 5),)})
    chain = BurdenChain(CONFIG, Scene.build(effects={"landing": "surface"}, outputs=("profile",),
                                            numerics={"warmup_charges": 0}))
    with pytest.raises(PhysicallyImpossible) as caught:
        chain.run(1.4, matrix=matrix)
    tip_depth = float(tip_position(CONFIG.furnace.chute, np.radians(2.0))[1])
    surface, tip = (float(x) for x in re.findall(r"at (-?\d+\.\d+) m", caught.value.reason))
    assert caught.value.field == "matrix.ore.gear_9" and "tip_buried" in caught.value.reason
    assert tip == round(tip_depth, 2) == -0.22 and surface <= tip


def test_a_repeated_what_if_charges_on_the_kept_warm_bed_with_the_same_answer():
    kept = chain("profile", "ratio_profile")
    first, again = kept.run(3.0), kept.run(3.0)
    fresh = chain("profile", "ratio_profile").run(3.0)
    reused = [{s.name: s for s in r.diagnostics.stages}["charge"].residuals["warmup_reused"] for r in (first, again)]
    assert reused == [0.0, 1.0]
    for result in (again, fresh):
        assert result.bed.to_dict() == first.bed.to_dict()
        assert np.array_equal(result.ratio_profile.ore_fraction, first.ratio_profile.ore_fraction, equal_nan=True)
    assert kept.run(3.1).diagnostics.stages[1].residuals["warmup_reused"] == 0.0  # another stock line


def test_the_kept_warm_beds_are_bounded():
    from burden.model.scene import WARM_BEDS_KEPT

    c = chain("profile", grid_cells=8)
    for i in range(WARM_BEDS_KEPT + 5):
        c.run(2.0 + 0.01 * i)
    assert len(c._warm_beds) == WARM_BEDS_KEPT
    assert c.run(2.0).diagnostics.stages[1].residuals["warmup_reused"] == 0.0  # the oldest was dropped


def test_a_correction_table_row_equals_the_single_correction_at_its_stock_line():
    c = chain("angles")
    run = c.correction_table([1.4, 3.0, 4.0, 5.5])
    table = run.corrections
    assert table.corrected_angle.shape == (4, 11) and len(table.status) == 4
    for row, line in enumerate(table.stock_line):
        single = c.run(line)
        assert table.corrected_angle[row] == pytest.approx([a.corrected_angle for a in single.angles], abs=1e-12)
        assert table.status[row] == [a.status for a in single.angles]
    assert table.corrected_angle[0] == pytest.approx([g.chute_angle for g in run.gears], abs=np.radians(1e-4))


@pytest.mark.parametrize("lines, field", [([], "stock_lines"), ([3.0, 99.0], "stock_lines[1]"),
                                          ([12.0], "stock_lines[0]"), ([3.0] * 1001, "stock_lines"),
                                          (["3"], "stock_lines[0]"), ([3.0, True], "stock_lines[1]"),
                                          ([3.0, None], "stock_lines[1]"), ([[3.0], [3.0, 4.0]], "stock_lines[0]"),
                                          (3.0, "stock_lines"),
                                          (np.array([3.0, 4.0], dtype=np.float32).reshape(2, 1), "stock_lines"),
                                          (np.array([]), "stock_lines"), (np.full(1001, 3.0), "stock_lines"),
                                          (np.array([3.0, 3.5, np.nan, 99.0]), "stock_lines[2]"),
                                          (np.array([3.0, 7.0]), "stock_lines[1]"),
                                          (np.array([3.0, 3.5, 3000.0]), "stock_lines[2]"),
                                          (np.array([3.0, 3.5, 4.0, 3.0]) < 3.5, "stock_lines[0]")])
def test_a_correction_table_refuses_bad_stock_lines(lines, field):
    """An array as a list: 1 to 1,000 lines, each one refused named by its place (a 1-d array
    skipped the count; an empty one was 'not enough values to unpack')."""
    with pytest.raises(InvalidInput) as caught:
        chain("angles").correction_table(lines)
    assert caught.value.field == field


@pytest.mark.parametrize("call, field", [
    (lambda c: c.run(10**400), "stock_line"),
    (lambda c: c.correction_table([3.0, 10**400]), "stock_lines[1]"),
    (lambda c: c.run(3.0, batches=[("ore", 10**400)]), "batches[0].mass"),
    (lambda c: BurdenChain(CONFIG, Scene.build(outputs=("angles",), numerics={"angle_tolerance": 10**400})),
     "numerics.angle_tolerance"),
], ids=["stock line", "table", "batch mass", "numerics"])
def test_an_int_too_large_for_a_float_is_refused_naming_its_field(call, field):
    """float() and math.isfinite() raise OverflowError for it: it came out of the Python API as that."""
    with pytest.raises(InvalidInput) as caught:
        call(chain("angles"))
    assert caught.value.field == field


def test_a_correction_tables_stock_line_is_refused_as_a_single_correction_refuses_it():
    """The table checks its lines as one array and names the first refused by the same check as
    ``run``: 3000 m (mm typed for m) gets the same reason and hint."""
    c = chain("angles")
    with pytest.raises(InvalidInput) as single:
        c.run(3000.0)
    with pytest.raises(InvalidInput) as table:
        c.correction_table([3.0, 3.5, 3000.0])
    assert (table.value.field, table.value.reason) == ("stock_lines[2]", single.value.reason)
    assert "did you mean 3 m?" in table.value.reason


def test_a_correction_table_names_every_stock_line_it_refuses():
    """The first refused was the only one named; a bad stock line 0 came before any other."""
    with pytest.raises(InvalidInputs) as caught:
        chain("angles").correction_table([9.0, 3.0, np.nan, 2.0, 3000.0])
    assert [e.field for e in caught.value.errors] == ["stock_lines[0]", "stock_lines[2]", "stock_lines[4]"]
    assert (caught.value.field, caught.value.reason) == ("stock_lines[0]", caught.value.errors[0].reason)
    assert "did you mean 3 m?" in caught.value.errors[2].reason


def test_warnings_name_the_gear_and_say_what_to_look_at(tmp_path):
    steep = load_furnace(furnace_file(tmp_path / "f.toml",
                                       ("tilt_range_deg = [0.0, 50.0]", "tilt_range_deg = [0.0, 60.0]")))
    wall = ChargingMatrix({"ore": (Gear(9, np.radians(56.0), 3),), "coke": CONFIG.matrix.gears["coke"]})
    result = BurdenChain(steep, Scene.build(outputs=("angles",))).run(1.4, matrix=wall)  # L beyond the wall
    [ore] = [a for a in result.angles if a.material == "ore"]
    assert ore.warnings == ("attenuation_extrapolated", "wall_collision")
    said = [w for w in result.warnings if w.material == "ore"]
    assert [w.kind for w in said] == ["attenuation_extrapolated", "wall_collision"]
    assert said[1].message.startswith("ore gear 9: the stream hits the wall at ") and said[1].gear == 9


def test_a_warm_up_that_has_not_settled_is_a_warning():
    settled = chain("profile").run(3.0)
    unsettled = chain("profile", warmup_charges=1).run(3.0)
    assert [w.kind for w in settled.warnings] == []
    assert [w.kind for w in unsettled.warnings] == ["warmup_not_settled"]
    assert "more warmup_charges settle it" in unsettled.warnings[0].message


def test_no_warm_up_lays_the_charge_on_the_level_bed_without_a_settling_warning():
    level = chain("profile", warmup_charges=0).run(3.0)
    [charge] = [s for s in level.diagnostics.stages if s.name == "charge"]
    assert level.warnings == () and "warmup_surface_change_m" not in charge.residuals
    assert charge.tolerances["warmup_charges"] == 0


def test_a_gear_held_at_the_tilt_limit_says_so(tmp_path):
    narrow = load_furnace(furnace_file(tmp_path / "f.toml",
                                       ("tilt_range_deg = [0.0, 50.0]", "tilt_range_deg = [0.0, 44.0]")))
    result = BurdenChain(narrow, Scene.build(outputs=("angles",))).run(0.3)
    held = [a for a in result.angles if a.status == "at_tilt_limit"]
    assert held and all(a.corrected_angle == np.radians(44.0) and "at_tilt_limit" in a.warnings for a in held)
    said = [w for w in result.warnings if w.kind == "at_tilt_limit"]
    assert len(said) == len(held) and "the limit of the chute's tilt range" in said[0].message


def test_the_chain_keeps_the_gears_of_the_matrix_it_last_corrected():
    c, matrix = chain("angles"), CONFIG.matrix
    kept = c.gears(matrix)
    assert c.gears(matrix.with_gears(matrix.gears)) is kept  # an equal matrix, made anew as the service does
    assert not kept.nominal.flags.writeable
    steeper = matrix.with_gears({"ore": [Gear(g.number, g.chute_angle + 0.01, g.rings) for g in matrix.gears["ore"]]})
    moved = c.gears(steeper)
    assert moved.rows == tuple(steeper.rows()) and moved.nominal.tolist() == [g.chute_angle for _, g in steeper.rows()]
    assert [a.chute_angle for a in c.run(3.0, matrix=steeper).angles] == moved.nominal.tolist()
