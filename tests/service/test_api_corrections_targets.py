"""The scene's correction over HTTP and the CLI, and centre charging in a dump (docs/model.md,
"Which correction keeps the profile", "Centre charging")."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from burden.service.cli import app
from burden.service.schemas import MATRIX_EXAMPLE

from .api_bodies import dump_body

CORRECTION = {"stock_line_m": 3.0, "matrix": MATRIX_EXAMPLE}


@pytest.mark.parametrize("correction", ["eq12", "path_line", "ratio_profile"])
def test_a_correction_names_its_target_and_reports_it(shared_client, correction):
    answer = shared_client.post("/v1/corrections", json={**CORRECTION, "scene": {"correction": correction}})
    assert answer.status_code == 200, answer.text
    body = answer.json()
    assert body["diagnostics"]["models"]["correction"] == correction
    assert all(g["status"] == "ok" and g["target_falling_point_m"] is not None for g in body["gears"])
    if correction == "ratio_profile":
        residuals = body["diagnostics"]["stages"][0]["residuals"]
        assert (residuals["charge_evaluations"] > 0
                and residuals["ore_fraction_rms"] <= residuals["ore_fraction_rms_start"])


def test_without_a_correction_the_furnace_files_is_used(shared_client):
    body = shared_client.post("/v1/corrections", json=CORRECTION).json()
    assert body["diagnostics"]["models"]["correction"] == "eq12"


def test_a_correction_table_refuses_the_profile_match_with_the_reason(shared_client):
    answer = shared_client.post("/v1/corrections/table", json={"stock_lines_m": [3.0], "matrix": MATRIX_EXAMPLE,
                                                               "scene": {"correction": "ratio_profile"}})
    assert answer.status_code == 422
    [problem] = answer.json()["detail"]
    assert problem["field"] == "scene.correction" and "closed-form target" in problem["reason"]
    unknown = shared_client.post("/v1/corrections", json={**CORRECTION, "scene": {"correction": "wall"}})
    assert unknown.status_code == 422


def test_a_dump_with_a_centre_coke_gear_is_logged_and_charges_the_axis(client):
    centre = MATRIX_EXAMPLE["coke"] + [{"gear": 3, "angle_deg": 10.0, "rings": 2}]
    answer = client.post("/v1/dumps", json=dump_body("centre-coke", "coke", 1.6, matrix=centre))
    assert answer.status_code == 201, answer.text
    [gear] = [g for g in answer.json()["gears"] if g["gear"] == 3]
    assert gear["status"] == "axis_fall" and gear["falling_point_m"] == 0.0 and gear["corrected_angle_deg"] == 10.0
    ore = client.post("/v1/dumps", json=dump_body("centre-ore", "ore", 1.6))
    assert ore.status_code == 201 and ore.json()["ratio_profile"]["ore_fraction"][0] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("command", ["correct", "charge"])
def test_the_cli_takes_the_correction(command):
    out = CliRunner().invoke(app, [command, "--stock-line", "3.0", "--correction", "path_line", "--json"])
    assert out.exit_code == 0, out.output
    assert json.loads(out.output)["diagnostics"]["models"]["correction"] == "path_line"
    bad = CliRunner().invoke(app, [command, "--stock-line", "3.0", "--correction", "wall"])
    assert bad.exit_code == 2 and "eq12, path_line, ratio_profile" in bad.output
