"""The replay against real servers: in process (the ``client`` fixture) and ``burden serve`` over HTTP."""

from __future__ import annotations

import json
import time
import warnings
from importlib import resources

import httpx
import pytest
from typer.testing import CliRunner

from burden.model import default_furnace
from burden.model.errors import InvalidInput
from burden.service.app import create_app
from burden.service.bench.server import running_server
from burden.service.cli import app
from burden.service.config import Settings
from burden.service.replay import (
    ACCEPTED,
    TRANSPORT,
    Replayer,
    furnace_matrices,
    read_trace,
    service_matrices,
)
from burden.service.replay_plot import replay_figure
from tests.paper import furnace_file
from tests.service.conftest import BASE_URL
from tests.service.figure_checks import drawn, overlaps
from tests.service.raw_http import refusing_port

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # Starlette's notice that its TestClient will move to httpx2
    from fastapi.testclient import TestClient

HEADER = "time_s,dump_id,material,stock_line_m,batch_mass_kg,matrix,expect\n"


def trace(tmp_path, prefix, rows, name="trace.csv"):
    path = tmp_path / name
    path.write_text(HEADER + "".join(f"{r}\n" for r in rows).replace("{p}", prefix))
    return path


MIXED = ["0,{p}-1,coke,1.40,8800,,ok", "300,{p}-2,ore,1.40,36000,,ok", "600,{p}-3,coke,2.6,8800,,ok",
         "900,{p}-4,ore,2.6,36000,\"41,39,37/3,3,3\",ok", "1000,{p}-2,ore,1.40,36000,,ok",
         "1100,{p}-2,ore,1.45,36000,,409", "1200,{p}-5,coke,nan,8800,,422", "1300,{p}-6,coke,,8800,,client"]


def test_the_service_matrices_are_the_furnace_files(client):
    assert service_matrices(client) == furnace_matrices(default_furnace())


def test_a_trace_replayed_in_process_is_judged_row_by_row(client, tmp_path):
    report = Replayer(client, service_matrices(client)).play([read_trace(trace(tmp_path, "in", MIXED))])
    assert [o.kind for o in report.outcomes] == [ACCEPTED] * 5 + ["http_409", "http_422", "client:missing_value"]
    assert report.ok
    assert [o.status_code for o in report.outcomes[:5]] == [201] * 5
    override = report.outcomes[3]
    assert [g["gear"] for g in override.gears] == [9, 8, 7] and override.gears[0]["angle_deg"] == 41.0
    assert all(g["corrected_angle_deg"] < g["angle_deg"] for g in override.gears)
    assert [g["corrected_angle_deg"] for g in report.outcomes[0].gears] == pytest.approx(
        [41, 39, 37, 34, 30, 25], abs=1e-3)
    logged = client.get("/v1/dumps").json()["dumps"]
    assert sorted(d["dump_id"] for d in logged) == [f"in-{n}" for n in range(1, 5)]


def test_traces_follow_each_other_on_one_clock(client, tmp_path):
    first = read_trace(trace(tmp_path, "c1", ["100,{p}-1,coke,1.4,8800", "400,{p}-2,ore,1.4,36000"], "one.csv"))
    second = read_trace(trace(tmp_path, "c2", ["50,{p}-1,coke,1.4,8800"], "two.csv"))
    report = Replayer(client, service_matrices(client)).play([first, second])
    assert [o.clock_s for o in report.outcomes] == [0.0, 300.0, 300.0]
    assert report.traces == ["one.csv", "two.csv"]


def test_a_missing_api_key_is_an_unexpected_refusal_and_the_key_is_accepted(tmp_path):
    settings = Settings(db=str(tmp_path / "keyed.db"), api_key="s3cret")
    rows = [read_trace(trace(tmp_path, "key", ["0,{p}-1,coke,1.4,8800"]))]
    with TestClient(create_app(settings), base_url=BASE_URL) as keyed:
        refused = Replayer(keyed, service_matrices(keyed)).play(rows)
        accepted = Replayer(keyed, service_matrices(keyed), api_key="s3cret").play(rows)
    assert refused.outcomes[0].kind == "http_401" and not refused.ok
    assert accepted.outcomes[0].kind == ACCEPTED and accepted.ok


def test_an_unreachable_service_is_reported_per_row_and_the_replay_goes_on(tmp_path):
    rows = [read_trace(trace(tmp_path, "gone", ["0,{p}-1,coke,1.4,8800", "1,{p}-2,ore,1.4,36000"]))]
    with refusing_port() as port, httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=2.0) as nowhere:
        report = Replayer(nowhere, furnace_matrices(default_furnace())).play(rows)
        with pytest.raises(InvalidInput, match="cannot read the furnace's matrices"):
            service_matrices(nowhere)
    assert [o.kind for o in report.outcomes] == [TRANSPORT, TRANSPORT]
    assert not report.ok and "ConnectError" in report.outcomes[0].reason


def test_a_negative_speed_is_refused(client):
    with pytest.raises(InvalidInput, match="--speed"):
        Replayer(client, {}, speed=-1.0)


def test_a_speed_paces_the_rows_by_their_recorded_gaps(client, tmp_path):
    rows = [read_trace(trace(tmp_path, "pace", ["0,{p}-1,coke,1.4,8800", "250,{p}-2,ore,1.4,36000"]))]
    started = time.monotonic()
    report = Replayer(client, service_matrices(client), speed=1000.0).play(rows)
    assert time.monotonic() - started >= 0.25  # sleeping never ends early: a lower bound, not a timing
    assert report.ok


def test_the_figure_draws_the_stock_line_every_gear_and_the_refusals(client, tmp_path):
    report = Replayer(client, service_matrices(client)).play([read_trace(trace(tmp_path, "fig", MIXED))])
    fig = replay_figure(report)
    _, depth, angle = fig.axes
    assert depth.yaxis_inverted()
    assert sorted(line.get_label() for line in angle.get_lines() if not line.get_label().startswith("_")) == sorted(
        [f"coke gear {g}" for g in (9, 8, 7, 6, 5, 4)] + [f"ore gear {g}" for g in (9, 8, 7, 6, 5)])
    assert len(depth.collections[0].get_segments()) == 3  # the 409, the NaN and the missing stock line
    assert list(depth.get_lines()[0].get_ydata()) == [1.40, 1.40, 2.6, 2.6, 1.40]


def test_every_gear_line_has_its_own_colour_and_no_trace_name_overlaps_another(client, tmp_path):
    long = trace(tmp_path, "long", ["0,{p}-1,coke,1.4,8800", "36000,{p}-2,ore,1.6,36000"], "long.csv")
    short = [trace(tmp_path, f"s{n}", ["0,{p}-1,coke,1.5,8800"], f"short-{n}.csv") for n in range(3)]
    report = Replayer(client, service_matrices(client)).play([read_trace(p) for p in (long, *short)])
    fig = replay_figure(report)
    band, _, angle = fig.axes
    colours = [line.get_color() for line in angle.get_lines() if not line.get_label().startswith("_")]
    assert len(colours) == 11 and len({tuple(c) for c in colours}) == 11
    names = band.texts
    assert [t.get_text() for t in names] == ["long.csv", "short-0.csv", "short-1.csv", "short-2.csv"]
    assert not overlaps(names, drawn(fig))  # the three short traces start within 0.1 % of the axis


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("replay-cli")) as server:
        yield server


def run(*args):
    return CliRunner().invoke(app, ["replay", *map(str, args)])


def test_burden_replay_prints_the_summary_and_writes_the_report_and_the_plot(served, tmp_path):
    path = trace(tmp_path, "cli", MIXED)
    result = run(path, "--url", served.url, "--report", tmp_path / "r.json", "--plot", tmp_path / "r.png")
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == "replayed 1 trace(s), 8 rows: 5 accepted, 3 errors, 0 not as expected"
    assert "  client:missing_value        1 expected    0 unexpected" in lines
    assert any(line.startswith("latency over 7 requests: p50 ") for line in lines)
    assert "corrected angle [deg] of ore against the stock line, nominal 41,39,37:" in lines
    assert any(line.startswith("  expected   trace.csv:7 cli-2 (expect 409) http_409: dump_id:") for line in lines)
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["ok"] is True and report["rows"] == 8 and report["accepted"] == 5
    assert report["outcomes"][6]["stock_line_m"] is None and report["outcomes"][6]["kind"] == "http_422"
    assert (tmp_path / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_burden_replay_exits_1_when_an_answer_is_not_as_expected(served, tmp_path):
    result = run(trace(tmp_path, "exit", ["0,{p}-1,coke,1.4,8800,,422", "1,{p}-2,coke,-1.5,8800,,ok"]),
                 "--url", served.url)
    assert result.exit_code == 1
    assert "UNEXPECTED trace.csv:2 exit-1 (expect 422) accepted: " in result.output
    assert ("UNEXPECTED trace.csv:3 exit-2 (expect ok) http_422: stock_line_m: -1.5 m lies outside this furnace's "
            "operating stock lines") in result.output


def test_burden_replay_exits_2_on_a_malformed_trace_or_an_unreachable_service(served, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,dump,material,stock_line_m,batch_mass_kg\n0,x,coke,1.4,8800\n")
    result = run(bad, "--url", served.url)
    assert result.exit_code == 2 and "unknown: dump" in result.output
    with refusing_port() as port:
        result = run(trace(tmp_path, "nowhere", ["0,{p}-1,coke,1.4,8800"]), "--url", f"http://127.0.0.1:{port}")
    assert result.exit_code == 2 and "cannot read the furnace's matrices" in result.output


def test_burden_replay_takes_the_matrices_of_a_furnace_file(served, tmp_path):
    furnace = tmp_path / "furnace.toml"
    text = resources.files("burden.model.data").joinpath("furnace_1080.toml").read_text()
    furnace.write_text(text.replace("{ gear = 9, angle_deg = 42.0, rings = 3 }",
                                    "{ gear = 9, angle_deg = 43.5, rings = 3 }"))
    result = run(trace(tmp_path, "file", ["0,{p}-1,ore,1.4,36000"]), "--url", served.url, "--furnace", furnace)
    assert result.exit_code == 0, result.output
    assert "nominal 43.5,40,38,35,31:" in result.output


def test_a_trace_matrix_takes_the_gears_of_the_services_furnace(tmp_path):
    furnace = furnace_file(tmp_path / "furnace.toml", ("gears = [9, 8, 7, 6, 5, 4, 3, 2, 1]",
                                                       "gears = [11, 10, 9, 8, 7, 6, 5, 4]"))
    path = trace(tmp_path, "own", ['0,{p}-1,coke,1.4,8800,"41,39/3,3",ok'])
    with running_server(tmp_path / "server", furnace_file=str(furnace)) as server:
        result = run(path, "--url", server.url, "--report", tmp_path / "r.json")
    assert result.exit_code == 0, result.output
    [row] = json.loads((tmp_path / "r.json").read_text())["outcomes"]
    assert [g["gear"] for g in row["gears"]] == [11, 10]
