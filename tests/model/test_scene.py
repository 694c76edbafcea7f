"""Scenes: presets, effects, outputs and the stages they run (docs/model.md, "Scenes: effects and outputs")."""

import re

import numpy as np
import pytest

from burden.model import BurdenChain, Scene, default_furnace, load_furnace
from burden.model.effects import Effects
from burden.model.errors import BurdenError, InvalidInput, UnknownName
from tests.paper import WIDE_STOCK_LINES, furnace_file


@pytest.mark.parametrize("outputs, stages", [
    (("angles",), ("correction",)),
    (("trajectories",), ("correction", "trajectories")),
    (("profile",), ("correction", "charge")),
    (("ratio_profile",), ("correction", "charge", "ratio")),
    (("layers", "angles"), ("correction", "charge", "layers")),
])
def test_outputs_decide_the_stages(outputs, stages):
    assert Scene.build(outputs=outputs).stages == stages


def test_angles_alone_run_only_the_correction():
    result = BurdenChain(default_furnace(), Scene.build(outputs=("angles",))).run(3.0)
    assert [s.name for s in result.diagnostics.stages] == ["correction"]
    assert result.trajectories is None and result.ratio_profile is None and result.profile is None
    stage = result.diagnostics.stages[0]
    assert stage.seconds > 0
    assert stage.tolerances["angle_tolerance_rad"] == pytest.approx(np.radians(1e-4))
    assert stage.residuals["max_falling_point_residual_m"] < 1e-5


def test_the_original_preset_is_the_papers_original_model():
    effects = Scene.build("original").effects
    assert (effects.initial_velocity, effects.attenuation, effects.constant_k) == (False, "constant", 0.8)
    assert effects.chute_rotation == "paper"


def test_effects_override_the_preset_and_are_recorded():
    scene = Scene.build("original", {"chute_rotation": "physical", "coriolis": True}, ("angles",))
    diagnostics = BurdenChain(default_furnace(), scene).run(3.0).diagnostics
    assert diagnostics.preset == "original"
    assert diagnostics.effects.chute_rotation == "physical" and diagnostics.effects.coriolis
    assert diagnostics.effects.attenuation == "constant"  # kept from the preset


@pytest.mark.parametrize("kwargs, field, listed", [
    ({"preset": "best"}, "scene.preset", "improved, original"),
    ({"effects": {"colioris": True}}, "scene.effects", "coriolis"),
    ({"effects": {"attenuation": "cubic"}}, "scene.effects.attenuation", "constant, dem_linear"),
    ({"effects": {"chute_rotation": "fast"}}, "scene.effects.chute_rotation", "off, paper, physical"),
    ({"effects": {"landing": "moon"}}, "scene.effects.landing", "stock_line, surface"),
    ({"outputs": ["angels"]}, "scene.outputs", "angles"),
    ({"numerics": {"grid": 3}}, "scene.numerics", "grid_cells"),
])
def test_unknown_names_list_the_valid_ones(kwargs, field, listed):
    with pytest.raises(UnknownName) as caught:
        Scene.build(**kwargs)
    assert caught.value.field == field
    assert listed in str(caught.value)


@pytest.mark.parametrize("kwargs", [{"outputs": []}, {"effects": {"coriolis": "yes"}},
                                    {"effects": {"constant_k": 0.0}}, {"effects": {"constant_k": float("nan")}},
                                    {"effects": {"constant_k": "abc"}}, {"effects": {"constant_k": True}},
                                    {"numerics": {"ode_rtol": 0.5}}, {"numerics": {"warmup_charges": 1.5}},
                                    {"numerics": {"ode_rtol": 1e-14}},  # below what scipy's integrator runs with
                                    {"numerics": {"angle_tolerance": "1e-4"}}, {"numerics": {"angle_grid_step": None}}])
def test_invalid_scene_values_are_refused(kwargs):
    with pytest.raises(InvalidInput):
        Scene.build(**kwargs)


@pytest.mark.parametrize("numerics, says", [
    ({"warmup_charges": 21}, "numerics.warmup_charges: must be an integer in [0, 20], got 21"),
    ({"max_iterations": 0}, "numerics.max_iterations: must be an integer in [1, 1000], got 0"),
    ({"angle_tolerance": -1.0}, "numerics.angle_tolerance: must be a positive number [rad], got -1.0"),
    ({"volume_tolerance": 0.5}, "numerics.volume_tolerance: must lie in (0, 0.1], got 0.5"),
    ({"min_coke_thickness": 0.0}, "numerics.min_coke_thickness: must be a positive thickness [m], got 0.0"),
    ({"ode_rtol": 0.5}, "numerics.ode_rtol: must lie in [1e-13, 1e-2], got 0.5"),
    ({"angle_grid_step": 20.0}, "angle_grid_step: must lie in [0.000175, 0.175] rad (0.01 to 10 deg), got 20.0"),
    ({"angle_grid_step": 1.0}, "got 1.0: the step is in radians (1 deg is 0.01745 rad)"),  # degrees typed
])
def test_a_refused_numeric_names_the_value_and_a_unit_slip(numerics, says):
    with pytest.raises(InvalidInput) as caught:
        Scene.build(numerics=numerics)
    assert says in str(caught.value)
    assert ("in radians" in str(caught.value)) == ("in radians" in says)


@pytest.mark.parametrize("kwargs, field, says", [
    ({"effects": {"coriolis": True}}, "scene.effects", "expected Effects, got dict"),
    ({"numerics": None}, "scene.numerics", "expected Numerics, got NoneType"),
    ({"outputs": ["angles"]}, "scene.outputs", "expected tuple, got list"),
    ({"outputs": ()}, "scene.outputs", "must name at least one of angles"),
    ({"preset": "best"}, "scene.preset", "valid values are improved, original"),
    ({"outputs": ("angles", "angels")}, "scene.outputs", "unknown value 'angels'"),
    ({"correction": "eq13"}, "scene.correction", "valid values are eq12, path_line, ratio_profile"),
    ({"effects": Effects(constant_k=0.5)}, "scene.effects.constant_k", "read only with attenuation 'constant'"),
])
def test_a_scene_made_directly_is_checked_as_build_checks_it(kwargs, field, says):
    """``Scene(...)`` without :meth:`Scene.build`: a mapping where an object belongs, or a name
    build would refuse, is an error naming the field when the scene is made, not an
    AttributeError when a chain first runs it."""
    with pytest.raises(BurdenError, match=says) as caught:
        Scene(**kwargs)
    assert caught.value.field == field


def test_a_constant_k_the_dem_attenuation_would_not_read_is_refused():
    with pytest.raises(InvalidInput, match="read only with attenuation 'constant'") as caught:
        Scene.build(effects={"constant_k": 0.5})
    assert caught.value.field == "scene.effects.constant_k"
    assert Scene.build(effects={"constant_k": 0.5, "attenuation": "constant"}).effects.constant_k == 0.5
    assert Scene.build("original", {"constant_k": 0.5}).effects.constant_k == 0.5  # the paper's constant k
    assert Scene.build(effects={"constant_k": 0.8}).effects.attenuation == "dem_linear"  # as an answer echoes it


def test_a_gear_without_a_corrected_angle_has_no_warning_of_a_flight_it_does_not_make(tmp_path):
    # every tip lies below a -1 m stock line: the search's angles fly nowhere, and k there is not a warning
    chain = BurdenChain(load_furnace(furnace_file(tmp_path / "f.toml", WIDE_STOCK_LINES)), Scene.build())
    gears = chain.run(-1.0).angles
    assert {g.status for g in gears} == {"tip_buried"}
    assert not any(g.warnings or g.attenuation_extrapolated or g.wall_collision for g in gears)


def test_trajectory_points_start_on_the_chute_and_end_on_the_stock_line():
    chain = BurdenChain(default_furnace(), Scene.build(outputs=("trajectories",)))
    run = chain.trajectories("sinter", np.radians([30.0]), 2.0)
    assert run.radius[0, 0] == 0.0  # the impact on the chute, on the axis
    assert run.radius[0, -1] == pytest.approx(run.trajectories.falling_point[0])
    assert run.depth[0, -1] == pytest.approx(2.0)
    assert run.radius[0, 1] == pytest.approx(run.trajectories.launch.radius[0])  # the chute tip
    assert np.all(np.diff(run.depth[0]) > 0)


def test_trajectories_on_a_surface_below_the_stock_line_land_on_it_and_say_so():
    from burden.model.descent import flat_bed

    config, angles = default_furnace(), np.radians([30.0, 40.0])
    chain = BurdenChain(config, Scene.build(effects={"landing": "surface"}))
    bed = flat_bed(config.furnace, 3.0, 64)  # the bed never rises: a 2 m stock line finds it at 3 m
    run = chain.trajectories("coke", angles, 2.0, bed)
    on_3m = chain.trajectories("coke", angles, 3.0, bed)
    assert run.trajectories.falling_point == pytest.approx(on_3m.trajectories.falling_point, abs=1e-9)
    assert [(w.kind, w.material) for w in run.warnings] == [("stock_line_shortfall", "coke")]
    assert "1.00 m below the 2 m stock line" in run.warnings[0].message
    assert run.diagnostics.stages[0].residuals["stock_line_shortfall_m"] == pytest.approx(1.0, abs=1e-9)
    assert on_3m.warnings == () and on_3m.diagnostics.stages[0].residuals["stock_line_shortfall_m"] < 1e-9
    flat = BurdenChain(config).trajectories("coke", angles, 2.0, bed)  # the bed is only for landing: surface
    assert flat.warnings == () and flat.diagnostics.stages[0].residuals == {}


def test_changed_effects_are_those_that_differ_from_the_preset():
    from burden.model.scene import changed_effects

    assert changed_effects("improved", Scene.build().effects) == {}
    assert changed_effects("original", Scene.build("original", {"coriolis": True}).effects) == {"coriolis": True}
    assert changed_effects("improved", Scene.build("original").effects) == {  # Table 7's two models
        "initial_velocity": False, "attenuation": "constant"}


def test_a_matrix_material_missing_from_the_sequence_is_refused():
    from burden.model.charging import ChargingMatrix, Gear

    gear = (Gear(9, np.radians(40.0), 3),)
    with pytest.raises(InvalidInput, match="not in the sequence: ore"):
        ChargingMatrix({"coke": gear, "ore": gear}, ("coke",))


@pytest.mark.parametrize("make, field, says", [
    (lambda: BurdenChain("paper.toml"), "config", "expected FurnaceConfig, got str"),
    (lambda: BurdenChain(default_furnace(), {"preset": "original"}), "scene", "expected Scene, got dict"),
    (lambda: BurdenChain(default_furnace()).run("3.0"), "stock_line", "expected a depth [m] as a number, got str"),
    (lambda: BurdenChain(default_furnace()).run(None), "stock_line", "got NoneType"),
    (lambda: BurdenChain(default_furnace()).run(True), "stock_line", "got bool"),
    (lambda: BurdenChain(default_furnace()).run(3.0, [1.4]), "reference_stock_line", "got list"),
    (lambda: BurdenChain(default_furnace()).run(3.0, matrix={"ore": ()}), "matrix", "expected ChargingMatrix"),
    (lambda: BurdenChain(default_furnace()).run(3.0, bed={}), "bed", "expected BurdenBed, got dict"),
    (lambda: BurdenChain(default_furnace()).run(3.0, batches=[("ore",)]), "batches[0]",
     "expected a (material, mass [kg]) pair, got ('ore',)"),
    (lambda: BurdenChain(default_furnace()).run(3.0, batches={"ore": 36e3}), "batches[0]", "pair, got 'ore'"),
    (lambda: BurdenChain(default_furnace()).run(3.0, batches=[("ore", "36000")]), "batches[0].mass",
     "expected a mass [kg] as a number, got str"),
])
def test_a_chain_refuses_what_is_not_a_furnace_a_scene_a_depth_or_a_batch(make, field, says):
    """A library caller's slip is an error naming the argument, not a TypeError or AttributeError
    from inside the model (an empty dict as the scene was taken as the default scene)."""
    with pytest.raises(InvalidInput, match=re.escape(says)) as caught:
        make()
    assert caught.value.field == field


def test_numpy_numbers_are_depths():
    chain = BurdenChain(default_furnace())
    assert chain.run(np.float32(3.0)).angles == chain.run(3.0).angles == chain.run(np.int64(3)).angles


def test_the_search_residual_leaves_out_gears_held_at_the_tilt_limit():
    chain = BurdenChain(default_furnace())
    result = chain.run(0.0)  # the outer gears would leave the chute's 50 deg tilt range
    held = [g.residual for g in result.angles if g.status == "at_tilt_limit"]
    reached = [g.residual for g in result.angles if g.status == "ok"]
    assert held and max(held) > 0.1
    stage = result.diagnostics.stages[0].residuals["max_falling_point_residual_m"]
    assert stage == max(reached) < 1e-4
    table = chain.correction_table([0.0, 3.0]).diagnostics.stages[0].residuals["max_falling_point_residual_m"]
    assert table < 1e-4
