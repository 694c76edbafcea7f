"""``burden trajectory`` and ``burden correct`` as a process engineer uses them."""

import csv
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from burden.service.cli import app
from tests.paper import CONFIG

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
    out = run("trajectory", "--preset", "original", "--stock-line", "2.0", "--angles", "45", "--json")
    # Table 7's 3.07 m is Eq. 3's free flight; the stream meets the wall 3.04 m out first
    result = json.loads(out.output)["results"][0]
    assert result["free_falling_point_m"] == pytest.approx(3.07, abs=0.03) and result["wall_collision"]


def test_trajectory_table_names_statuses_and_collisions():
    out = run("trajectory", "--angles", "10,45,70", "--stock-line", "8")
    assert out.exit_code == 0, out.output
    assert "axis_fall" in out.output and "stalled" in out.output and "wall collision" in out.output


def test_trajectory_json_has_no_nan():
    out = run("trajectory", "--angles", "0,70,90", "--json", "--points")
    assert "NaN" not in out.output and "Infinity" not in out.output
    rows = json.loads(out.output)["results"]
    assert rows[1]["falling_point_m"] is None and rows[1]["status"] == "stalled"


def test_trajectory_defaults_to_the_furnace_files_reference_stock_line(tmp_path):
    assert json.loads(run("trajectory", "--json").output)["stock_line_m"] == CONFIG.reference_stock_line
    text = (Path(__file__).parents[2] / "model" / "data" / "furnace_1080.toml").read_text()
    moved = tmp_path / "furnace.toml"
    moved.write_text(text.replace("reference_stock_line_m = 1.4", "reference_stock_line_m = 1.9"))
    out = run("trajectory", "--furnace", str(moved))
    assert out.exit_code == 0, out.output
    assert out.output.startswith("sinter at a 1.9 m stock line")


def corrections_at(line: float) -> list[float]:
    return [g["corrected_angle_deg"]
            for g in json.loads(run("correct", "--stock-line", str(line), "--json").output)["gears"]]


def test_correct_at_several_stock_lines_prints_one_table():
    out = run("correct", "--stock-line", "2", "--stock-line", "3", "--stock-line", "4.5")
    assert out.exit_code == 0, out.output
    lines = out.output.splitlines()
    assert lines[1].split() == ["gear", *[w for m, n in [("coke", g) for g in (9, 8, 7, 6, 5, 4)] +
                                          [("ore", g) for g in (9, 8, 7, 6, 5)] for w in (m, str(n))]]
    assert lines[2].split()[2:] == ["41.00", "39.00", "37.00", "34.00", "30.00", "25.00",
                                    "42.00", "40.00", "38.00", "35.00", "31.00"]
    rows = {float(line.split()[0]): [float(v) for v in line.split()[1:]] for line in lines[4:]}
    assert list(rows) == [2.0, 3.0, 4.5]
    for line, angles in rows.items():
        assert angles == pytest.approx(corrections_at(line), abs=0.006)


def test_a_range_of_stock_lines_goes_to_csv_on_stdout_or_to_a_file(tmp_path):
    out = run("correct", "--stock-lines", "1.4:4.0:0.2", "--csv", "-")
    assert out.exit_code == 0, out.output
    rows = list(csv.DictReader(io.StringIO(out.output)))
    assert [float(r["stock_line_m"]) for r in rows] == pytest.approx([1.4 + 0.2 * i for i in range(14)])
    assert float(rows[0]["ore_9_deg"]) == pytest.approx(42.0, abs=1e-3)  # at the reference, the nominal angle
    assert [float(rows[8][f"coke_{g}_deg"]) for g in (9, 8, 7, 6, 5, 4)] + [
        float(rows[8][f"ore_{g}_deg"]) for g in (9, 8, 7, 6, 5)] == pytest.approx(corrections_at(3.0), abs=1e-4)
    target = tmp_path / "table.csv"
    written = run("correct", "--stock-lines", "1.4:2.0:0.3", "--stock-line", "3", "--csv", str(target))
    assert written.exit_code == 0 and "table written to" in written.output
    assert [r["stock_line_m"] for r in csv.DictReader(target.open())] == ["3", "1.4", "1.7", "2"]


def test_a_csv_table_says_what_its_angles_were_computed_for():
    """A CSV read alone (by a PLC loader, in a spreadsheet) names its reference, correction, model and furnace."""
    out = run("correct", "--stock-lines", "2.0:2.4:0.2", "--reference", "1.6", "--correction", "path_line",
              "--effect", "coriolis=true", "--csv", "-")
    assert out.exit_code == 0, out.output
    rows = list(csv.DictReader(io.StringIO(out.output)))
    assert len(rows) == 3
    for row in rows:
        assert (row["reference_stock_line_m"], row["correction"], row["model"], row["furnace"]) == (
            "1.6", "path_line", "improved model, effects coriolis=true", "1080 m3 blast furnace (Chen et al.)")


def test_correct_plots_nominal_against_corrected_or_the_table(tmp_path):
    for args, name in ((("--stock-line", "4.0"), "one.png"), (("--stock-lines", "1.4:4.0:0.4"), "many.png")):
        out = run("correct", *args, "--plot", str(tmp_path / name))
        assert out.exit_code == 0, out.output
        assert (tmp_path / name).read_bytes().startswith(b"\x89PNG") and "plot written to" in out.output


def test_correct_at_3_m():
    out = run("correct", "--stock-line", "3.0", "--json")
    assert out.exit_code == 0, out.output
    gears = json.loads(out.output)["gears"]
    assert len(gears) == 11
    assert all(g["corrected_angle_deg"] < g["angle_deg"] for g in gears)
    assert all(abs(g["falling_point_m"] - g["target_falling_point_m"]) < 1e-4 for g in gears)


@pytest.mark.parametrize("command, option, name", [
    (("correct", "--stock-line", "3.0"), "--plot", "c.png"),
    (("correct", "--stock-line", "3.0"), "--csv", "c.csv"),
    (("charge", "--stock-line", "3.0", "--warmup", "0"), "--plot", "c.png"),
])
def test_json_on_standard_output_stays_json_when_a_file_is_written_too(tmp_path, command, option, name):
    out = run(*command, "--json", option, str(tmp_path / name))
    assert out.exit_code == 0, out.output
    assert json.loads(out.output)["gears"] and (tmp_path / name).stat().st_size > 0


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
    (("correct", "--stock-line", "20"), "error: --stock-line: must lie in"),
    (("correct", "--stock-line", "3", "--stock-line", "8"), "error: --stock-line or --stock-lines: 8 m lies outside"),
    (("correct", "--stock-line", "3", "--reference", "9"), "error: --reference: 9 m lies outside"),
    (("correct", "--stock-line", "3", "--ore", "42,40/0,3"), "error: --ore, entry 1 (rings): must be an integer"),
    (("correct", "--stock-line", "3", "--correction", "x"), "error: --correction: unknown value 'x'"),
    (("charge", "--stock-line", "1.66", "--effect", "landing=surface", "--warmup", "1"),
     "error: --coke, gear 4: ring 16 of the batch: tip_buried"),  # was "--coke (gear_4)"
    (("charge", "--stock-line", "3", "--cells", "2"), "error: --cells: must be an integer in [4, 4096]"),
    (("trajectory", "--angles", "95"), "error: --angles: angle 1 is 95 deg; chute angles from the vertical lie in"),
    (("correct", "--stock-line", "3", "--ore", "42,40/3"), "--ore"),
    (("trajectory", "--material", "slag"), "error: --material: unknown value 'slag'"),
    (("trajectory", "--angles", "20,abc"), "--angles"),
    (("trajectory", "--effect", "coriolis"), "key=value"),
    (("trajectory", "--effect", "landing=moon"), "error: --effect landing: unknown value 'moon'"),
    (("correct",), "error: --stock-line: give a stock line"),
    (("correct", "--stock-lines", "1.4:4"), "error: --stock-lines: expected START:STOP:STEP"),
    (("correct", "--stock-lines", "4:1.4:0.2"), "error: --stock-lines: needs finite numbers, STEP > 0"),
    (("correct", "--stock-lines", "1:10:0.001"), "error: --stock-lines: gives 9001 stock lines"),
    (("correct", "--stock-lines", "1:2:1e-300"), "error: --stock-lines: gives 1e+300 stock lines"),  # 301 digits
    (("correct", "--stock-line", "3", "--csv", "-", "--json"), "error: --json: prints to standard output"),
    (("correct", "--stock-line", "2", "--stock-line", "3", "--json"), "error: --json: answers one stock line"),
    (("correct", "--stock-line", "3", "--csv", "/nonexistent/t.csv"), "error: --csv: the folder"),
])
def test_bad_input_exits_2_naming_the_field(args, message):
    out = run(*args)
    assert out.exit_code == 2
    assert message in out.output and "Traceback" not in out.output


def test_the_console_script_runs():
    burden = Path(sys.executable).with_name("burden")
    done = subprocess.run([str(burden), "correct", "--stock-line", "3.0"], capture_output=True, text=True, timeout=60,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert "ore" in done.stdout and "coke" in done.stdout


@pytest.mark.parametrize("command", [[], ["trajectory"], ["correct"], ["charge"], ["serve"], ["replay"], ["bench"],
                                     ["bench", "accuracy"], ["bench", "speed"], ["bench", "isolation"]])
def test_every_help_text_renders(command):
    out = run(*command, "--help")
    assert out.exit_code == 0, out.output
    assert "Usage" in out.output


UNITS = {("trajectory", "--stock-line"): "[m]", ("trajectory", "--angles"): "[deg]",
         ("correct", "--stock-line"): "[m]", ("correct", "--stock-lines"): "[m]", ("correct", "--reference"): "[m]",
         ("correct", "--ore"): "[deg]", ("correct", "--coke"): "[deg]", ("charge", "--stock-line"): "[m]",
         ("charge", "--ore-mass"): "[kg]", ("charge", "--coke-mass"): "[kg]", ("replay", "--timeout"): "[s]",
         ("replay", "--speed"): "[-]"}


@pytest.mark.parametrize(("command", "option"), UNITS)
def test_every_option_of_a_quantity_gives_its_unit_in_brackets(command, option):
    """--timeout said "Seconds", --ore and --coke gave their angles no unit, --speed none."""
    (param,) = [p for p in typer.main.get_command(app).commands[command].params if option in p.opts]
    assert UNITS[command, option] in param.help


def test_a_vertical_chute_is_not_taken_for_radians():
    """--angles 0 was refused: "these look like radians (0 rad is 0.0 deg)"."""
    out = run("trajectory", "--angles", "0", "--json")
    assert out.exit_code == 0, out.output
    assert json.loads(out.output)["results"][0]["status"] == "axis_fall"
    assert "look like radians (0.7 rad is 40.1 deg)" in run("trajectory", "--angles", "0,0.7").output


@pytest.mark.parametrize("where", ["missing/charge.png", "."])
def test_a_plot_that_cannot_be_written_is_refused_before_any_work(tmp_path, where):
    done = run("charge", "--stock-line", "3.0", "--plot", str(tmp_path / where))
    assert done.exit_code == 2 and "--plot" in done.output and "Traceback" not in done.output


def test_a_furnace_file_that_is_not_utf8_is_refused(tmp_path):
    path = tmp_path / "furnace.toml"
    path.write_bytes(b'name = "caf\xe9"\n')
    done = run("correct", "--stock-line", "3.0", "--furnace", str(path))
    assert done.exit_code == 2 and "not UTF-8" in done.output


def test_warnings_are_shown_in_the_tables_where_operators_look():
    out = run("correct", "--stock-line", "1.4", "--ore", "46,40/3,3")
    assert out.exit_code == 0, out.output
    assert "ok; attenuation_extrapolated" in out.output
    assert "warning: ore gear 9: k is extrapolated at 46.00 deg" in out.output
    charge = run("charge", "--stock-line", "3", "--warmup", "1")
    assert "warning: the surface under the reported charge still moved" in charge.output


def test_a_table_of_close_stock_lines_labels_each_with_the_digits_it_needs():
    out = run("correct", "--stock-lines", "0.001:0.004:0.001")
    assert out.exit_code == 0, out.output
    labels = [line.split()[0] for line in out.output.splitlines()[4:]]
    assert labels == ["0.001", "0.002", "0.003", "0.004"]
    assert [line.split()[0] for line in run("correct", "--stock-lines", "1.4:1.8:0.2").output.splitlines()[4:]] == [
        "1.40", "1.60", "1.80"]


def test_a_speed_that_rounds_to_zero_prints_as_zero_not_minus_zero():
    out = run("trajectory", "--angles", "90")  # v1 is -9.7e-17 m/s there
    assert out.exit_code == 0, out.output
    assert "-0.00" not in out.output and " 0.00 " in out.output


@pytest.mark.parametrize("command", [("correct", "--stock-line", "3"), ("correct", "--stock-lines", "2:3:1"),
                                     ("trajectory",), ("charge", "--stock-line", "3", "--warmup", "0")])
def test_a_heading_names_the_effects_changed_from_the_preset(command):
    heading = run(*command, "--effect", "coriolis=true", "--effect", "chute_rotation=off").output.splitlines()[0]
    assert "improved model, effects chute_rotation=off coriolis=true" in heading
    assert "effects" not in run(*command).output.splitlines()[0]
