"""The furnace file: the paper's furnace by default (Table 6), a plant's own from TOML."""

import math
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from burden.model import BurdenChain, Scene, default_furnace, load_furnace
from burden.model.errors import InvalidInput
from burden.model.furnace_file import FurnaceFileInvalid


def default_text():
    return resources.files("burden.model.data").joinpath("furnace_1080.toml").read_text()


ORE = [(9, 42.0, 0.733, 3), (8, 40.0, 0.698, 3), (7, 38.0, 0.663, 3), (6, 35.0, 0.611, 3), (5, 31.0, 0.541, 2)]
"""The default furnace's ore matrix: gear, angle [deg] as its file gives it, the same in radians, rings."""
ORE_DEG = "".join(f"  {{ gear = {g}, angle_deg = {deg}, rings = {r} }},\n" for g, deg, _, r in ORE)
ORE_RAD = "".join(f"  {{ gear = {g}, angle_deg = {rad}, rings = {r} }},\n" for g, _, rad, r in ORE)


def test_the_default_furnace_is_the_papers_with_its_stated_assumptions():
    c = default_furnace()
    f = c.furnace
    assert (f.throat_radius, f.throat_height, f.stack_height, f.stock_rod_radius) == (3.0, 1.7, 12.6, 2.7)
    assert math.degrees(f.stack_angle) == pytest.approx(83.0)
    ch = f.chute
    assert (ch.length, ch.offset, ch.tip_clearance, ch.valve_height) == (2.6, 0.8, 0.25, 4.15)
    assert ch.rotation_speed == pytest.approx(2 * math.pi * 8 / 60)
    assert math.degrees(f.feeder.throttle_opening) == pytest.approx(45.0) and f.feeder.pipe_diameter == 0.6
    assert c.reference_stock_line == 1.4 and c.correction == "eq12"
    assert c.batch_mass == {"coke": 8800.0, "ore": 36000.0}
    assert [round(math.degrees(g.chute_angle)) for g in c.matrix.gears["ore"]] == [42, 40, 38, 35, 31]
    assert [g.rings for g in c.matrix.gears["coke"]] == [3, 3, 3, 3, 2, 2]
    assert [g.number for g in c.matrix.gears["coke"]] == [9, 8, 7, 6, 5, 4]
    assert c.matrix.sequence == ("coke", "ore")
    assert sorted(c.materials) == ["coke", "ore", "pellet", "sinter"]


def test_a_plant_file_changes_the_answers(tmp_path):
    path = tmp_path / "plant.toml"
    path.write_text(default_text().replace("speed_rpm = 8.0", "speed_rpm = 12.0"))
    mine = BurdenChain(load_furnace(path), Scene.build(outputs=("trajectories",)))
    paper = BurdenChain(default_furnace(), Scene.build(outputs=("trajectories",)))
    fast = mine.trajectories("sinter", math.radians(40), 2.0).trajectories.falling_point
    slow = paper.trajectories("sinter", math.radians(40), 2.0).trajectories.falling_point
    assert fast != pytest.approx(slow)


def test_a_furnace_file_may_add_a_material(tmp_path):
    extra = ('\n[materials.lump]\nkind = "ore"\nfriction = 0.5\nbulk_density_kg_m3 = 2000.0\n'
             'initial_velocity = { intercept_m_s = 1.3, per_opening_m_s_deg = 0.008, per_diameter_m_s_mm = 7e-4 }\n'
             'attenuation = { intercept = 0.97, per_deg = -0.012, fit_range_deg = [20.0, 45.0] }\n'
             'repose = { inner_deg = 30.0, outer_intercept_deg = 20.0, outer_per_chute = 0.3 }\n')
    path = tmp_path / "plant.toml"
    path.write_text(default_text() + extra)
    assert load_furnace(path).material("lump").friction == 0.5


@pytest.mark.parametrize("old, new, field", [
    ("speed_rpm = 8.0", "sped_rpm = 8.0", "chute.speed_rpm"),  # missing, and the misspelt key is unknown
    ("length_m = 2.6", "length_m = 2.6\ncolour = 1", "chute.colour"),
    ("offset_m = 0.8 ", "offset_m = 'wide' ", "chute.offset_m"),
    ("stack_height_m = 12.6", "stack_height_m = nan", "geometry.stack_height_m"),
    ("throat_height_m = 1.7", "", "geometry.throat_height_m"),
    ("blend = { sinter = 0.75, pellet = 0.20 }", "blend = { sinter = 0.75, slag = 0.20 }", "materials.ore.blend"),
    ('sequence = ["coke", "ore"]', 'sequence = ["coke", "ore", "coal"]', "charging.coal"),
    ("{ gear = 9, angle_deg = 42.0, rings = 3 }", "{ gear = 9, angle_deg = 42.0, rings = 0 }", "charging.ore[0].rings"),
    ("{ gear = 9, angle_deg = 42.0, rings = 3 }", "{ gear = 12, angle_deg = 42.0, rings = 3 }", "charging.ore[0].gear"),
    ("{ gear = 9, angle_deg = 42.0, rings = 3 }", "{ gear = 9, angle_deg = 62.0, rings = 3 }",
     "charging.ore[0].angle_deg"),
    ("{ gear = 8, angle_deg = 40.0, rings = 3 }", "{ gear = 9, angle_deg = 40.0, rings = 3 }", "charging.ore"),
    ('sequence = ["coke", "ore"]', 'sequence = ["coke", "ore", "ore"]', "charging.sequence"),
    ('sequence = ["coke", "ore"]', 'sequence = [["coke"], "ore"]', "charging.sequence"),  # was a TypeError
    ("speed_rpm = 8.0", "speed_rpm = 1" + "0" * 400, "chute.speed_rpm"),  # was an OverflowError
    ("tilt_range_deg = [0.0, 50.0]", "tilt_range_deg = [0.0, 1" + "0" * 400 + "]", "chute.tilt_range_deg"),
    ("gears = [9, 8,", "gears = [100, 9, 8,", "chute.gears"),  # a gear the REST API could not name
    ("gears = [9, 8,", "gears = [-1, 9, 8,", "chute.gears"),
])
def test_a_wrong_key_is_named(tmp_path, old, new, field):
    """Misspelt, extra, mistyped, non-finite, missing and dangling entries name their key."""
    with pytest.raises(FurnaceFileInvalid) as caught:
        load_furnace(edited(tmp_path, (old, new)))
    assert field in [key for key, _ in caught.value.problems]


def edited(tmp_path, *replacements) -> Path:
    text = default_text()
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "furnace.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("old, new, key, hint", [
    ("throat_diameter_m = 6.0", "throat_diameter_m = 9000", "geometry.throat_diameter_m",
     "9000 m lies outside the plausible 2-15 m (throats of 100-5,500 m^3 furnaces): did you mean mm?"),
    ("pipe_diameter_mm = 600.0", "pipe_diameter_mm = 0.6", "feeder.pipe_diameter_mm",
     "did you mean m? 0.6 m is 600 mm"),
    ("stack_angle_deg = 83.0", "stack_angle_deg = 8", "geometry.stack_angle_deg",
     "measured from the vertical? From the horizontal it is 82 deg"),
    ("speed_rpm = 8.0", "speed_rpm = 0.84", "chute.speed_rpm", "did you mean rad/s?"),
    # was "did you mean mm? 140 mm is 0.14 m" alone, where the paper's 1.4 m is 140 cm
    ("reference_stock_line_m = 1.4", "reference_stock_line_m = 140", "charging.reference_stock_line_m",
     "did you mean mm or cm? 140 mm is 0.14 m, 140 cm is 1.4 m"),
    ("bulk_density_kg_m3 = 530.0", "bulk_density_kg_m3 = 0.53", "materials.coke.bulk_density_kg_m3",
     "did you mean t/m^3 or g/cm^3? 0.53 t/m^3 or g/cm^3 is 530 kg/m^3"),
    ("batch_mass_kg = { ore = 36000.0, coke = 8800.0 }", "batch_mass_kg = { ore = 36.0, coke = 8800.0 }",
     "charging.batch_mass_kg.ore", "did you mean t? 36 t is 36000 kg"),
    ("tilt_range_deg = [0.0, 50.0]", "tilt_range_deg = [0.0, 0.87]", "chute.tilt_range_deg",
     "look like radians (0.87 rad is 49.8 deg)"),
    (ORE_DEG, ORE_RAD, "charging.ore", "look like radians (0.733 rad is 42.0 deg)"),
    ("fit_range_deg = [20.0, 45.0]", "fit_range_deg = [0.35, 0.79]", "materials.sinter.attenuation.fit_range_deg",
     "look like radians (0.35 rad is 20.1 deg)"),
])
def test_implausible_values_are_refused_with_the_range_and_the_likely_slip(tmp_path, old, new, key, hint):
    with pytest.raises(FurnaceFileInvalid) as caught:
        load_furnace(edited(tmp_path, (old, new)))
    reasons = dict(caught.value.problems)
    assert hint in reasons[key]


def test_a_blend_whose_mass_fractions_sum_past_one_is_refused(tmp_path):
    """Each fraction was checked alone, and the weights normalised: 0.75 + 0.30 (for 0.20) was read as
    71 % sinter and 29 % pellet."""
    blend = "blend = { sinter = 0.75, pellet = 0.20 }"
    with pytest.raises(FurnaceFileInvalid) as caught:
        load_furnace(edited(tmp_path, (blend, "blend = { sinter = 0.75, pellet = 0.30 }")))
    assert dict(caught.value.problems)["materials.ore.blend"].startswith("the mass fractions sum to 1.05, more than")
    rounded = load_furnace(edited(tmp_path, (blend, "blend = { sinter = 0.80, pellet = 0.204 }")))  # rounding
    assert rounded.materials["ore"].kind == "ore"


def test_every_problem_of_a_file_is_reported_at_once_with_the_nearest_key(tmp_path):
    path = edited(tmp_path, ("throat_diameter_m = 6.0", "throat_diameter_m = 9000"),
                  ("pipe_diameter_mm = 600.0", "pipe_diamter_mm = 600.0"), ("friction = 0.36", "friction = -1"))
    with pytest.raises(FurnaceFileInvalid) as caught:
        load_furnace(path)
    reasons = dict(caught.value.problems)
    assert set(reasons) == {"geometry.throat_diameter_m", "feeder.pipe_diameter_mm", "feeder.pipe_diamter_mm",
                            "materials.pellet.friction"}
    assert reasons["feeder.pipe_diamter_mm"] == "is not a known key; did you mean 'pipe_diameter_mm'?"
    assert reasons["feeder.pipe_diameter_mm"] == "is missing"
    assert str(caught.value).startswith("furnace_file: 4 problem(s): ")


@pytest.mark.parametrize("old, new, key", [
    ("fit_range_deg = [20.0, 45.0]", "fit_range_deg = [45.0, 20.0]", "materials.sinter.attenuation.fit_range_deg"),
    ("stock_line_range_m = [0.0, 6.0]", "stock_line_range_m = [6.0, 0.0]", "charging.stock_line_range_m"),
    ("tilt_range_deg = [0.0, 50.0]", "tilt_range_deg = [50.0, 0.0]", "chute.tilt_range_deg"),
])
def test_a_range_written_high_first_is_refused_naming_it(tmp_path, old, new, key):
    with pytest.raises(FurnaceFileInvalid) as caught:
        load_furnace(edited(tmp_path, (old, new)))
    assert dict(caught.value.problems)[key] == "must be [low, high] with low < high"


def test_a_file_saved_with_a_byte_order_mark_reads_as_without(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_text(default_text(), encoding="utf-8-sig")
    assert load_furnace(path) == default_furnace()


def test_an_unreadable_file_is_an_error(tmp_path):
    with pytest.raises(InvalidInput, match="cannot read"):
        load_furnace(tmp_path / "missing.toml")


def test_a_furnace_file_in_json_is_told_to_be_toml(tmp_path):
    path = tmp_path / "furnace.json"
    path.write_text('{"name": "BF 1"}')
    with pytest.raises(InvalidInput, match=r"Invalid statement \(at line 1, column 1\); a furnace file is TOML"):
        load_furnace(path)


def test_the_shipped_file_parses_as_plain_toml():
    assert tomllib.loads(default_text())["name"].startswith("1080")


def test_every_plausible_range_is_documented():
    from burden.model.plausible import RANGES

    docs = (Path(__file__).resolve().parents[2] / "docs" / "model.md").read_text()
    for key, r in RANGES.items():
        assert f"| `{key}` | {r.low:g} to {r.high:g} {r.unit} |" in docs, key


def test_the_correction_is_a_key_of_the_furnace_file_checked_by_name(tmp_path):
    path_line = load_furnace(edited(tmp_path, ('correction = "eq12"', 'correction = "path_line"')))
    assert path_line.correction == "path_line"
    with pytest.raises(FurnaceFileInvalid) as caught:
        load_furnace(edited(tmp_path, ('correction = "eq12"', 'correction = "eq_12"')))
    assert dict(caught.value.problems)["charging.correction"] == (
        "unknown value 'eq_12'; valid values are eq12, path_line, ratio_profile")
    # a plant's file written before the key existed keeps the paper's correction
    assert load_furnace(edited(tmp_path, ('correction = "eq12"', ''))).correction == "eq12"


def test_the_throat_height_and_the_specified_stock_line_are_separate_keys(tmp_path):
    config = load_furnace(edited(tmp_path, ("throat_height_m = 1.7", "throat_height_m = 2.2"),
                                 ("reference_stock_line_m = 1.4", "reference_stock_line_m = 1.2")))
    assert (config.furnace.throat_height, config.reference_stock_line) == (2.2, 1.2)


def test_an_integer_of_more_digits_than_python_converts_is_refused_as_unreadable(tmp_path):
    """tomllib raises a ValueError for it that is no TOMLDecodeError: the CLI printed its traceback."""
    with pytest.raises(InvalidInput) as caught:
        load_furnace(edited(tmp_path, ("speed_rpm = 8.0", "speed_rpm = 1" + "0" * 5000)))
    assert caught.value.reason.endswith("furnace.toml: it holds an integer of more than 4,300 digits")


def test_a_furnace_file_that_cannot_be_read_is_refused_with_the_reason_once(tmp_path):
    """Was "cannot read X: [Errno 2] No such file or directory: 'X'": the path twice."""
    with pytest.raises(InvalidInput) as caught:
        load_furnace(tmp_path / "missing.toml")
    assert caught.value.reason == f"cannot read {tmp_path / 'missing.toml'}: No such file or directory"
