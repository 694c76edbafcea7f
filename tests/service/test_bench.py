"""The accuracy benchmark's references are converged: finer settings agree far better than the
coarsest. Times are measured but never asserted (that is what ``burden bench`` is for)."""

import csv

import pytest

from burden.service.bench.accuracy import STUDIES


def errors(knob):
    points = STUDIES[knob](True)
    assert all(p.timing.median > 0 for p in points)
    return {p.setting: p.error for p in points}


def test_root_search_reference_is_converged():
    e = errors("root search")
    assert e["illinois, converged (reference)"] == 0.0
    assert e["illinois, tol 1e-06 deg"] < 1e-3 * e["bisection, ND = 2"]
    assert e["bisection, ND = 14"] < e["bisection, ND = 10"] < e["bisection, ND = 6"] < e["bisection, ND = 2"]


def test_coriolis_ode_reference_is_converged():
    e = errors("chute motion")
    assert e["Coriolis ODE, rtol 1e-09"] < 1e-2 * e["Coriolis ODE, rtol 0.001"]
    assert e["Coriolis ODE, rtol 1e-06"] < e["Coriolis ODE, rtol 0.001"]
    # the side-wall friction is a real effect, far above the integration error
    assert e["closed form, no Coriolis (Eq. 2)"] > 1e3 * e["Coriolis ODE, rtol 1e-06"]


def test_grid_reference_is_converged():
    e = errors("grid cells")
    assert e["1920 cells"] == 0.0
    assert e["240 cells"] < 0.2 * e["30 cells"]
    assert e["120 cells"] < e["60 cells"] < e["30 cells"]


def test_volume_tolerance_reference_is_converged():
    e = errors("volume tolerance")
    assert e["eps 1e-06"] < 1e-3 * e["eps 0.1"]


def test_landing_study_measures_the_flat_assumption():
    points = STUDIES["landing"](True)
    rose = [p.error for p in points if p.setting.startswith("stock_line") and "level" in p.error_name]
    moved = [p.error for p in points if p.setting.startswith("stock_line") and "L_surface" in p.error_name]
    assert len(rose) == 1 and 1.0 < rose[0] < 20.0  # the paper's "about 6 %": the level rises during a dump
    assert len(moved) == 1 and 1.0 < moved[0] < 50.0


def test_the_correction_study_compares_every_correction_at_3_and_4_m():
    points = STUDIES["correction"](True)
    e = {p.setting: p.error for p in points}
    assert set(e) == {f"{name}, {h:g} m" for name in ("nominal angles", "eq12", "path_line", "ratio_profile")
                      for h in (3.0, 4.0)}
    for h in ("3 m", "4 m"):
        assert e[f"ratio_profile, {h}"] < e[f"path_line, {h}"] < e[f"eq12, {h}"] < e[f"nominal angles, {h}"]


def test_the_improved_model_is_closer_to_the_dem_than_the_original():
    points = STUDIES["trajectory model"](True)
    table_7 = {p.setting: p.error for p in points if "Table 7" in p.error_name}
    assert table_7["improved"] < 2.0 < table_7["original"]
    assert table_7["original"] == pytest.approx(12.0, abs=0.5)  # the paper's 12.04 % at 45 deg


def test_bench_accuracy_cli_writes_csv_and_plot(tmp_path):
    from typer.testing import CliRunner

    from burden.service.cli import app

    out = CliRunner().invoke(app, ["bench", "accuracy", "--quick", "--only", "trajectory model",
                                   "--only", "trajectory_model",  # given twice (as a shell writes it), run once
                                   "--csv", str(tmp_path / "a.csv"), "--plot", str(tmp_path / "a.png")])
    assert out.exit_code == 0, out.output
    rows = list(csv.DictReader((tmp_path / "a.csv").open()))
    measured = [(r["knob"], r["setting"], r["error_name"]) for r in rows]
    assert measured and len(measured) == len(set(measured))
    assert (tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = CliRunner().invoke(app, ["bench", "accuracy", "--only", "colour"])
    assert bad.exit_code == 2 and "valid knobs" in bad.output


def test_the_speed_bench_measures_two_servers_side_by_side():
    """The plumbing of ``burden bench speed --previous``, with this release standing in for the previous
    one: every figure is measured on both and compared. No time is asserted."""
    from contextlib import ExitStack

    from burden.service.bench import speed
    from burden.service.bench.server import burden_command

    with ExitStack() as stack:
        servers = speed.Servers(stack, burden_command())
        clocks = speed.stage_clock_targets(servers, rounds=2)
        grown = speed.memory_target(servers, dumps=100, progress=False)
    assert [t.higher_is_better for t in clocks] == [True, True, True]
    assert all(t.previous > 0 and t.value > 0 and t.verdict in ("met", "MISSED") for t in clocks)
    assert grown[0].previous > 0 and grown[0].value > 0
    alone = speed.Target("a speed-up", "clock", None, 4.0, "x", higher_is_better=True)
    assert alone.verdict.startswith("not measured") and "not measured" in speed.table([alone], {})


def test_a_previous_release_that_is_no_program_is_refused_before_any_server_starts(tmp_path):
    from typer.testing import CliRunner

    from burden.service.cli import app

    for given in (str(tmp_path / "no-such-burden"), "'unclosed", ""):
        refused = CliRunner().invoke(app, ["bench", "speed", "--quick", "--previous", given])
        assert refused.exit_code == 2, refused.output
        assert refused.output.startswith("error: --previous: "), refused.output
        assert "Traceback" not in refused.output


def test_a_previous_release_that_does_not_serve_is_an_error_with_its_log(tmp_path):
    """A ``--previous`` program that runs but does not serve: ``error: <its command> serve: did not become
    ready; its log: ...`` with what it printed, status 2, and no traceback."""
    import subprocess

    from burden.service.bench.server import burden_command, environment

    previous = tmp_path / "old-burden"
    previous.write_text("#!/bin/sh\necho 'error: this release has no serve command'\nexit 2\n")
    previous.chmod(0o755)
    done = subprocess.run(burden_command() + ["bench", "speed", "--quick", "--previous", str(previous)],
                          env=environment({}), capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith(f"error: {previous} serve: did not become ready; its log:\n"
                                  "error: this release has no serve command"), done.stderr
    assert "Traceback" not in done.stderr + done.stdout
