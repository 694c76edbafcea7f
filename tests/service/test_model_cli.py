"""``burden trajectory`` and ``burden correct`` as a process engineer uses them."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from burden.service.cli import app

runner = CliRunner()


def run(*args):
    return runner.invoke(app, list(args))


def test_trajectory_reproduces_table_7_as_json():
    out = run("trajectory", "--material", "sinter", "--stock-line", "2.0", "--angles", "20,25,30,35,40,45", "--json")
    assert out.exit_code == 0, out.output
    rows = json.loads(out.output)["results"]
    assert [r["falling_point_m"] for r in rows] == pytest.approx([0.82, 1.22, 1.62, 2.02, 2.39, 2.75], abs=0.03)
    assert {r["status"] for r in rows} == {"ok"}


def test_trajectory_original_preset():
    out = run("trajectory", "--preset", "original", "--angles", "45", "--json")
    assert json.loads(out.output)["results"][0]["falling_point_m"] == pytest.approx(3.07, abs=0.03)


def test_trajectory_table_names_statuses_and_collisions():
    out = run("trajectory", "--angles", "10,45,70", "--stock-line", "8")
    assert out.exit_code == 0, out.output
    assert "no_chute_contact" in out.output and "stalled" in out.output and "wall collision" in out.output


def test_trajectory_json_has_no_nan():
    out = run("trajectory", "--angles", "0,70,90", "--json", "--points")
    assert "NaN" not in out.output and "Infinity" not in out.output
    rows = json.loads(out.output)["results"]
    assert rows[1]["falling_point_m"] is None and rows[1]["status"] == "stalled"


def test_correct_at_3_m():
    out = run("correct", "--stock-line", "3.0", "--json")
    assert out.exit_code == 0, out.output
    gears = json.loads(out.output)["gears"]
    assert len(gears) == 11
    assert all(g["corrected_angle_deg"] < g["angle_deg"] for g in gears)
    assert all(abs(g["falling_point_m"] - g["target_falling_point_m"]) < 1e-4 for g in gears)


def test_correct_with_a_matrix_on_the_command_line():
    out = run("correct", "--stock-line", "1.4", "--ore", "42,31/3,2/9,5", "--coke", "41/4", "--json")
    gears = json.loads(out.output)["gears"]
    assert [(g["material"], g["gear"], g["rings"]) for g in gears] == [("coke", 9, 4), ("ore", 9, 3), ("ore", 5, 2)]
    assert [g["corrected_angle_deg"] for g in gears] == pytest.approx([41.0, 42.0, 31.0], abs=1e-3)


def test_correct_table_reports_the_solver():
    out = run("correct", "--stock-line", "4.0")
    assert out.exit_code == 0
    assert "root search:" in out.output and "iterations" in out.output


@pytest.mark.parametrize("args, message", [
    (("correct", "--stock-line", "20"), "stock_line"),
    (("correct", "--stock-line", "3", "--ore", "42,40/3"), "--ore"),
    (("trajectory", "--material", "slag"), "material: unknown value 'slag'"),
    (("trajectory", "--angles", "20,abc"), "--angles"),
    (("trajectory", "--effect", "coriolis"), "key=value"),
    (("trajectory", "--effect", "landing=moon"), "scene.effects.landing"),
])
def test_bad_input_exits_2_naming_the_field(args, message):
    out = run(*args)
    assert out.exit_code == 2
    assert message in out.output


def test_the_console_script_runs():
    burden = Path(sys.executable).with_name("burden")
    done = subprocess.run([str(burden), "correct", "--stock-line", "3.0"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "ore" in done.stdout and "coke" in done.stdout


@pytest.mark.parametrize("command", [[], ["trajectory"], ["correct"], ["charge"], ["serve"], ["replay"], ["bench"],
                                     ["bench", "accuracy"], ["bench", "speed"], ["bench", "isolation"]])
def test_every_help_text_renders(command):
    out = run(*command, "--help")
    assert out.exit_code == 0, out.output
    assert "Usage" in out.output


@pytest.mark.parametrize("where", ["missing/charge.png", "."])
def test_a_plot_that_cannot_be_written_is_refused_before_any_work(tmp_path, where):
    done = run("charge", "--stock-line", "3.0", "--plot", str(tmp_path / where))
    assert done.exit_code == 2 and "--plot" in done.output and "Traceback" not in done.output


def test_a_furnace_file_that_is_not_utf8_is_refused(tmp_path):
    path = tmp_path / "furnace.toml"
    path.write_bytes(b'name = "caf\xe9"\n')
    done = run("correct", "--stock-line", "3.0", "--furnace", str(path))
    assert done.exit_code == 2 and "not UTF-8" in done.output
