"""The furnace file: the paper's furnace by default (Table 6), a plant's own from TOML."""

import math
import tomllib
from importlib import resources

import pytest

from burden.model import BurdenChain, Scene, default_furnace, load_furnace
from burden.model.errors import BurdenError, InvalidInput


def default_text():
    return resources.files("burden.model.data").joinpath("furnace_1080.toml").read_text()


def test_the_default_furnace_is_spec_9():
    c = default_furnace()
    f = c.furnace
    assert (f.throat_radius, f.throat_height, f.stack_height, f.stock_rod_radius) == (3.0, 1.4, 12.6, 2.7)
    assert math.degrees(f.stack_angle) == pytest.approx(83.0)
    ch = f.chute
    assert (ch.length, ch.offset, ch.tip_clearance, ch.valve_height) == (2.6, 0.8, 0.25, 4.15)
    assert ch.rotation_speed == pytest.approx(2 * math.pi * 8 / 60)
    assert math.degrees(f.feeder.throttle_opening) == pytest.approx(45.0) and f.feeder.pipe_diameter == 0.6
    assert c.reference_stock_line == 1.4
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
    ("speed_rpm = 8.0", "sped_rpm = 8.0", "chute.speed_rpm"),  # reported missing first
    ("length_m = 2.6", "length_m = 2.6\ncolour = 1", "chute.colour"),
    ("offset_m = 0.8 ", "offset_m = 'wide' ", "chute.offset_m"),
    ("stack_height_m = 12.6", "stack_height_m = nan", "geometry.stack_height_m"),
    ("throat_height_m = 1.4", "", "geometry.throat_height_m"),
    ("blend = { sinter = 0.75, pellet = 0.20 }", "blend = { sinter = 0.75, slag = 0.20 }", "materials.ore.blend"),
    ('sequence = ["coke", "ore"]', 'sequence = ["coke", "ore", "coal"]', "charging.coal"),
    ("{ gear = 9, angle_deg = 42.0, rings = 3 }", "{ gear = 9, angle_deg = 42.0, rings = 0 }", "matrix.ore[0].rings"),
])
def test_a_wrong_key_is_named(tmp_path, old, new, field):
    """Misspelt, extra, mistyped, non-finite, missing and dangling entries name their key."""
    text = default_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(BurdenError) as caught:
        load_furnace(path)
    assert caught.value.field == field


def test_an_unreadable_file_is_an_error(tmp_path):
    with pytest.raises(InvalidInput, match="cannot read"):
        load_furnace(tmp_path / "missing.toml")


def test_the_shipped_file_parses_as_plain_toml():
    assert tomllib.loads(default_text())["name"].startswith("1080")
