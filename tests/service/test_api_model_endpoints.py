"""POST /v1/trajectories and POST /v1/corrections in-process: the model's answers, units at the edge."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from burden.service.cli import app as cli
from burden.service.config import Settings
from tests.paper import WIDE_STOCK_LINES, furnace_file
from tests.service.api_bodies import CORRECTION, TRAJECTORY, dump_body
from tests.service.conftest import make_client

TABLE_7_IMPROVED = [0.82, 1.22, 1.62, 2.02, 2.39, 2.75]  # paper Table 7, sinter at a 2 m stock line
TABLE_7_ORIGINAL = [0.84, 1.26, 1.70, 2.15, 2.61, 3.07]


def test_trajectories_reproduce_table_7(client):
    answer = client.post("/v1/trajectories", json=TRAJECTORY)
    assert answer.status_code == 200, answer.text
    rows = answer.json()["results"]
    assert [r["angle_deg"] for r in rows] == pytest.approx(TRAJECTORY["angles_deg"])
    assert [r["falling_point_m"] for r in rows] == pytest.approx(TABLE_7_IMPROVED, abs=0.03)
    assert {r["status"] for r in rows} == {"ok"}
    assert [s["name"] for s in answer.json()["diagnostics"]["stages"]] == ["trajectories"]


def test_trajectories_with_the_original_preset(client):
    body = {**TRAJECTORY, "scene": {"preset": "original"}}
    rows = client.post("/v1/trajectories", json=body).json()["results"]
    # Table 7 is Eq. 3's free flight: at 45 deg the original model's stream meets the wall first
    assert [r["free_falling_point_m"] for r in rows] == pytest.approx(TABLE_7_ORIGINAL, abs=0.03)
    assert [r["wall_collision"] for r in rows] == [False] * 5 + [True]


def test_hard_regimes_are_statuses_with_null_not_nan(client):
    body = {"material": "sinter", "stock_line_m": 2.0, "angles_deg": [10, 70], "points": True}
    answer = client.post("/v1/trajectories", json=body)
    rows = answer.json()["results"]
    assert [r["status"] for r in rows] == ["axis_fall", "stalled"]
    assert rows[1]["falling_point_m"] is None
    assert "NaN" not in answer.text and "Infinity" not in answer.text
    buried = client.post("/v1/trajectories", json={**body, "stock_line_m": -0.5, "angles_deg": [40]}).json()
    assert buried["results"][0]["status"] == "tip_buried"


def test_points_only_when_asked(client):
    plain = client.post("/v1/trajectories", json=TRAJECTORY).json()["results"][0]
    with_points = client.post("/v1/trajectories", json={**TRAJECTORY, "points": True}).json()["results"][0]
    assert "points" not in plain
    assert len(with_points["points"]["r_m"]) == len(with_points["points"]["z_m"]) > 2


def test_landing_on_the_current_surface_differs_from_the_flat_stock_line(client):
    for material in ("coke", "ore"):
        assert client.post("/v1/dumps", json=dump_body(material, material)).status_code == 201
    flat = client.post("/v1/trajectories", json=TRAJECTORY).json()["results"]
    body = {**TRAJECTORY, "scene": {"effects": {"landing": "surface"}}}
    heaped = client.post("/v1/trajectories", json=body).json()["results"]
    assert [r["falling_point_m"] for r in heaped] != pytest.approx([r["falling_point_m"] for r in flat], abs=1e-3)


def test_landing_on_a_surface_below_the_stock_line_is_a_warning(client):
    for material in ("coke", "ore"):
        assert client.post("/v1/dumps", json=dump_body(f"deep-{material}", material, 6.0)).status_code == 201
    body = {**TRAJECTORY, "material": "coke", "scene": {"effects": {"landing": "surface"}}}
    answers = [client.post("/v1/trajectories", json={**body, "stock_line_m": line}).json() for line in (1.4, 2.0)]
    assert answers[0]["results"] == answers[1]["results"]  # the bed lies below both: it does not rise
    for answer in answers:
        assert [(w["kind"], w["material"]) for w in answer["warnings"]] == [("stock_line_shortfall", "coke")]
        assert answer["diagnostics"]["stages"][0]["residuals"]["stock_line_shortfall_m"] > 3.0
    assert client.post("/v1/trajectories", json=TRAJECTORY).json()["warnings"] == []


def test_corrections_equal_the_cli(client):
    """The service and ``burden correct --json`` share the presenters: the same numbers."""
    answer = client.post("/v1/corrections", json=CORRECTION)
    assert answer.status_code == 200, answer.text
    printed = CliRunner().invoke(cli, ["correct", "--stock-line", "3.0", "--json"])
    assert printed.exit_code == 0, printed.output
    assert answer.json()["gears"] == json.loads(printed.output)["gears"]
    assert answer.json()["reference_stock_line_m"] == 1.4
    assert set(answer.json()) == {"stock_line_m", "reference_stock_line_m", "gears", "warnings", "diagnostics"}


def test_corrections_run_only_the_stages_the_outputs_need(client):
    stages = client.post("/v1/corrections", json=CORRECTION).json()["diagnostics"]["stages"]
    assert [s["name"] for s in stages] == ["correction"]
    assert stages[0]["tolerances"]["angle_tolerance_rad"] > 0
    assert stages[0]["residuals"]["max_falling_point_residual_m"] < 1e-3
    body = {**CORRECTION, "scene": {"outputs": ["angles", "trajectories", "ratio_profile"]}}
    answer = client.post("/v1/corrections", json=body).json()
    assert [s["name"] for s in answer["diagnostics"]["stages"]] == ["correction", "charge", "trajectories", "ratio"]
    assert {"trajectories", "ratio_profile"} <= set(answer) and "layers" not in answer and "profile" not in answer
    ratio = answer["ratio_profile"]
    assert {"r_m", "r_over_R", "ore_fraction", "ore_to_coke"} <= set(ratio)
    assert all(f is None or 0 <= f <= 1 for f in ratio["ore_fraction"])
    assert len(answer["trajectories"]) == len(answer["gears"]) == 11


def test_a_material_left_out_comes_from_the_furnace_file(client):
    ore_only = {"stock_line_m": 3.0, "matrix": {"ore": [{"gear": 9, "angle_deg": 44.0, "rings": 2}]}}
    gears = client.post("/v1/corrections", json=ore_only).json()["gears"]
    ore = [g for g in gears if g["material"] == "ore"]
    assert [(g["gear"], g["angle_deg"], g["rings"]) for g in ore] == [(9, pytest.approx(44.0), 2)]
    assert sum(g["material"] == "coke" for g in gears) == 6


def test_corrected_angles_fall_as_the_stock_line_drops(client):
    """Eq. 12: a lower stock line moves the target outwards by H_d/tan(beta_s), reached at a smaller angle."""
    at = {h: client.post("/v1/corrections", json={**CORRECTION, "stock_line_m": h}).json()["gears"]
          for h in (1.4, 3.0, 4.0)}
    for g14, g3, g4 in zip(at[1.4], at[3.0], at[4.0]):
        assert g14["corrected_angle_deg"] == pytest.approx(g14["angle_deg"], abs=1e-3)
        assert g4["corrected_angle_deg"] < g3["corrected_angle_deg"] < g14["corrected_angle_deg"]


def test_an_impossible_charge_is_a_422_naming_the_physics(tmp_path):
    settings = Settings(db=str(tmp_path / "burden.db"),
                        furnace_file=furnace_file(tmp_path / "furnace.toml", WIDE_STOCK_LINES))
    with make_client(settings) as client:
        body = {**CORRECTION, "stock_line_m": -1.0, "scene": {"outputs": ["ratio_profile"]}}
        answer = client.post("/v1/corrections", json=body)
        assert answer.status_code == 422
        item = answer.json()["detail"][0]
        assert item["type"] == "physically_impossible" and "tip_buried" in item["reason"]
        angles_only = client.post("/v1/corrections", json={**CORRECTION, "stock_line_m": -1.0}).json()
        assert "tip_buried" in {g["status"] for g in angles_only["gears"]}
