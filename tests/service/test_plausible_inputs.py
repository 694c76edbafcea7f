"""Plant habits caught at the edges: unit slips in the furnace file, in dumps, in corrections and on
the command line are refused with the field, the reason and the likely fix, and nothing is logged."""

from __future__ import annotations

import subprocess

import pytest
from typer.testing import CliRunner

from burden.service.bench.server import burden_command, environment
from burden.service.cli import app as cli
from burden.service.config import Settings
from burden.service.schemas import MATRIX_EXAMPLE
from tests.paper import furnace_file
from tests.service.api_bodies import CORRECTION, dump_body
from tests.service.conftest import make_client

THREE_SLIPS = [("throat_diameter_m = 6.0", "throat_diameter_m = 9000", "9000 m", "did you mean mm?"),
               ("pipe_diameter_mm = 600.0", "pipe_diameter_mm = 0.6", "0.6 mm", "did you mean m?"),
               ("stack_angle_deg = 83.0", "stack_angle_deg = 8", "8 deg", "measured from the vertical?")]


def refusal(answer) -> dict:
    assert answer.status_code == 422, answer.text
    [item] = answer.json()["detail"]
    return item


@pytest.mark.parametrize("old, new, value, hint", THREE_SLIPS)
def test_burden_serve_refuses_an_implausible_furnace_file_with_status_2(tmp_path, old, new, value, hint):
    env = environment({"db": str(tmp_path / "x.db"),
                       "furnace_file": str(furnace_file(tmp_path / "f.toml", (old, new)))})
    done = subprocess.run(burden_command() + ["serve", "--port", "1"], env=env, capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 2, done.stderr
    assert value in done.stderr and hint in done.stderr and "Traceback" not in done.stderr


def test_every_slip_of_a_furnace_file_is_reported_in_one_run(tmp_path):
    path = furnace_file(tmp_path / "f.toml", *[(old, new) for old, new, _, _ in THREE_SLIPS])
    done = CliRunner().invoke(cli, ["correct", "--stock-line", "3", "--furnace", str(path)])
    assert done.exit_code == 2 and "3 problem(s)" in done.output
    assert all(hint in done.output for *_, hint in THREE_SLIPS)


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with make_client(Settings(db=str(tmp_path_factory.mktemp("plausible") / "burden.db"))) as c:
        yield c


def test_68_kg_of_ore_is_refused_naming_kg_and_the_nominal_batch(client):
    item = refusal(client.post("/v1/dumps", json=dump_body("t-1", "ore", 1.6, batch_mass_kg=68)))
    assert item["field"] == "batch_mass_kg"
    assert "nominal 36,000 kg batch" in item["reason"]
    assert item["reason"].endswith("; did you mean t? The mass is in kg: 68 t is 68,000 kg")
    assert client.get("/v1/dumps").json()["dumps"] == []


def test_8800_t_of_coke_is_refused(client):
    item = refusal(client.post("/v1/dumps", json=dump_body("t-2", "coke", 1.6, batch_mass_kg=8.8e6)))
    assert item["field"] == "batch_mass_kg"


def test_a_mass_neither_in_t_nor_in_g_is_told_only_its_unit(client):
    item = refusal(client.post("/v1/dumps", json=dump_body("t-4", "coke", 1.6, batch_mass_kg=1.0)))
    assert item["reason"].endswith("(2,200-35,200 kg); the mass is in kg")


def test_a_matrix_in_radians_is_refused_saying_so(client):
    radians = {"ore": [{"gear": 9, "angle_deg": 0.73, "rings": 3}, {"gear": 8, "angle_deg": 0.70, "rings": 3}]}
    item = refusal(client.post("/v1/corrections", json={**CORRECTION, "matrix": radians}))
    assert item["field"] == "matrix.ore" and "look like radians (0.73 rad is 41.8 deg)" in item["reason"]
    dump = dump_body("t-3", "ore", 1.6, matrix=radians["ore"])
    assert refusal(client.post("/v1/dumps", json=dump))["field"] == "matrix"


@pytest.mark.parametrize("row, field, words", [
    ({"gear": 12, "angle_deg": 42.0, "rings": 3}, "matrix.ore[0].gear", "gear 12 is not one of this furnace's gears"),
    ({"gear": 0, "angle_deg": 42.0, "rings": 3}, "matrix.ore[0].gear", "gear 0 is not one of"),
    ({"gear": 9, "angle_deg": 55.0, "rings": 3}, "matrix.ore[0].angle_deg", "outside the chute's tilt range 0-50 deg"),
])
def test_a_gear_the_furnace_does_not_have_or_an_angle_beyond_the_tilt_is_refused(client, row, field, words):
    item = refusal(client.post("/v1/corrections", json={**CORRECTION, "matrix": {"ore": [row]}}))
    assert item["field"] == field and words in item["reason"]
    item = refusal(client.post("/v1/dumps", json=dump_body("t-4", "ore", 1.6, matrix=[row])))
    assert item["field"] == field.replace("matrix.ore", "matrix")


@pytest.mark.parametrize("args, fix", [
    (["correct", "--stock-line", "12"], "did you mean 1.2 m?"),
    (["correct", "--stock-line", "1400"], "did you mean 1.4 m?"),  # in mm: past the furnace itself too
    (["correct", "--stock-line", "140"], "did you mean 1.4 m?"),  # in cm
    (["correct", "--stock-line", "3", "--reference", "140"], "did you mean 1.4 m?"),
    (["charge", "--stock-line", "3000"], "did you mean 3 m?"),
    (["trajectory", "--stock-line", "1600"], "did you mean 1.6 m?"),
])
def test_a_stock_line_typed_in_dm_cm_or_mm_gets_the_likely_fix(args, fix):
    done = CliRunner().invoke(cli, args)
    assert done.exit_code == 2 and fix in done.output


def test_a_stock_line_just_past_the_range_gets_no_unit_hint_and_its_digits():
    done = CliRunner().invoke(cli, ["correct", "--stock-line", "6.0000001"])
    assert done.exit_code == 2 and "6.0000001 m lies outside" in done.output and "did you mean" not in done.output
    # a trajectory keeps to the furnace's geometry: just past the stack's 14.3 m bottom is no slip of a unit
    done = CliRunner().invoke(cli, ["trajectory", "--stock-line", "14.3000001"])
    assert done.exit_code == 2 and "got 14.3000001" in done.output and "did you mean" not in done.output


def test_a_cli_table_names_each_stock_line_it_refuses_up_to_five():
    done = CliRunner().invoke(cli, ["correct", "--stock-lines", "5:12:1"])
    assert done.exit_code == 2
    lines = done.output.splitlines()
    assert [line.split(" m lies")[0][-2:].strip() for line in lines[:5]] == ["7", "8", "9", "10", "11"]
    assert lines[0].startswith("error: --stock-line or --stock-lines: 7 m lies outside")
    assert lines[5:] == ["... and 1 more, not listed"]


@pytest.mark.parametrize("value", ["nan", "inf", "1e300", "-3"])
def test_a_stock_line_outside_the_furnace_is_refused_saying_what_was_given(value):
    for command in (["trajectory", "--stock-line", value], ["correct", "--stock-line", "3", "--reference", value]):
        done = CliRunner().invoke(cli, command)
        assert done.exit_code == 2 and f"got {float(value):g}" in done.output, done.output


def test_the_cli_shorthand_numbers_gears_from_the_furnaces_own_table(tmp_path):
    path = furnace_file(tmp_path / "f.toml",
                        ("gears = [9, 8, 7, 6, 5, 4, 3, 2, 1]", "gears = [11, 10, 9, 8, 7, 6, 5, 4]"))
    done = CliRunner().invoke(cli, ["correct", "--stock-line", "3", "--furnace", str(path),
                                    "--ore", "42,40/3,3", "--json"])
    assert done.exit_code == 0, done.output
    assert '"gear": 11' in done.output and '"gear": 10' in done.output
    radians = CliRunner().invoke(cli, ["correct", "--stock-line", "3", "--ore", "0.73,0.7/3,3"])
    assert radians.exit_code == 2 and "look like radians" in radians.output


def test_the_documented_example_matrix_fits_the_default_furnace(client):
    assert client.post("/v1/corrections", json={**CORRECTION, "matrix": MATRIX_EXAMPLE}).status_code == 200


def test_echoed_numbers_come_back_as_given(client):
    matrix = {"coke": [{"gear": 9, "angle_deg": 30, "rings": 2}, {"gear": 8, "angle_deg": 29.3, "rings": 2}]}
    gears = client.post("/v1/corrections", json={**CORRECTION, "matrix": matrix}).json()["gears"]
    assert [g["angle_deg"] for g in gears if g["material"] == "coke"] == [30.0, 29.3]
    results = client.post("/v1/trajectories", json={"material": "sinter", "stock_line_m": 2.0,
                                                     "angles_deg": [20.1, 35, 44.7]}).json()["results"]
    assert [r["angle_deg"] for r in results] == [20.1, 35.0, 44.7]
