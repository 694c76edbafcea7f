"""Reading stock-line traces and judging answers (burden.service.replay), without a server."""

from __future__ import annotations

import http.server
import json
import math
import threading

import httpx
import pytest
from matplotlib import cbook

from burden.model import default_furnace
from burden.model.errors import InvalidInput
from burden.service.cli.replay import summary
from burden.service.replay import (
    ACCEPTED,
    INVALID_ANSWER,
    MISSING_VALUE,
    UNCLEAR_REFUSAL,
    UNPARSEABLE,
    Outcome,
    Replayer,
    Report,
    TraceRow,
    check_answer,
    dump_body,
    furnace_matrices,
    is_expected,
    non_finite_paths,
    read_trace,
    refusal_reason,
)
from burden.service.replay_plot import replay_figure
from tests.service.figure_checks import drawn

HEADER = "time_s,dump_id,material,stock_line_m,batch_mass_kg,matrix,expect\n"


def write(tmp_path, text, name="trace.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_trace_saved_with_a_byte_order_mark_reads_as_without(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_text(HEADER + "0,b-1,coke,1.41,8800,,ok\n", encoding="utf-8-sig")  # as a spreadsheet saves it
    (row,) = read_trace(path).rows
    assert row.problem is None and (row.dump_id, row.time_s) == ("b-1", 0.0)


def test_rows_keep_their_line_numbers_and_times_start_at_zero(tmp_path):
    path = write(tmp_path, "# a comment line\n" + HEADER + "600,a-1,coke,1.41,8800,,\n\n900,a-2,ore,1.39,36000,,ok\n")
    trace = read_trace(path)
    assert trace.name == "trace.csv"
    assert [(r.line, r.dump_id, r.time_s, r.expect) for r in trace.rows] == [(3, "a-1", 0.0, "ok"),
                                                                              (5, "a-2", 300.0, "ok")]
    assert trace.rows[0].stock_line_m == 1.41 and trace.rows[1].batch_mass_kg == 36000.0
    assert all(r.problem is None and r.measured_at is None for r in trace.rows)


def test_an_iso_time_column_is_sent_as_measured_at_and_paces_the_trace(tmp_path):
    path = write(tmp_path, "time,dump_id,material,stock_line_m,batch_mass_kg\n"
                           "2024-03-04T06:00:00Z,b-1,coke,1.4,8800\n2024-03-04T06:04:30Z,b-2,ore,1.4,36000\n")
    rows = read_trace(path).rows
    assert [r.time_s for r in rows] == [0.0, 270.0]
    assert rows[1].measured_at == "2024-03-04T06:04:30Z"
    assert dump_body(rows[1], {"ore": []})["measured_at"] == "2024-03-04T06:04:30Z"


def test_an_iso_time_without_an_offset_is_a_row_that_cannot_be_sent(tmp_path):
    path = write(tmp_path, "time,dump_id,material,stock_line_m,batch_mass_kg,expect\n"
                           "2024-03-04T06:00:00,n-1,coke,1.4,8800,client\n2024-03-04T06:04:30+01:00,n-2,ore,1.4,36000,\n")
    naive, aware = read_trace(path).rows
    assert naive.problem[0] == UNPARSEABLE and "UTC offset" in naive.problem[1] and naive.measured_at is None
    assert aware.problem is None and aware.measured_at == "2024-03-04T06:04:30+01:00"


def test_a_matrix_override_is_read_in_the_cli_notation_with_exact_degrees(tmp_path):
    path = write(tmp_path, HEADER + '0,c-1,ore,1.4,36000,"42.1,40,38/3,3,2",ok\n0,c-2,coke,1.4,8800,"41,39/3,3/7,6",\n')
    first, second = read_trace(path).rows
    assert first.matrix == [{"gear": 9, "angle_deg": 42.1, "rings": 3}, {"gear": 8, "angle_deg": 40.0, "rings": 3},
                            {"gear": 7, "angle_deg": 38.0, "rings": 2}]
    assert [g["gear"] for g in second.matrix] == [7, 6]
    assert dump_body(first, {"ore": "not used"})["matrix"] == first.matrix


def test_an_empty_matrix_means_the_furnace_files_matrix():
    matrices = furnace_matrices(default_furnace())
    assert [(g["gear"], g["angle_deg"], g["rings"]) for g in matrices["ore"]] == [
        (9, 42.0, 3), (8, 40.0, 3), (7, 38.0, 3), (6, 35.0, 3), (5, 31.0, 2)]
    assert [g["angle_deg"] for g in matrices["coke"]] == [41.0, 39.0, 37.0, 34.0, 30.0, 25.0]
    row = TraceRow("t", 2, 0.0, None, "d-1", "coke", 1.4, 8800.0, None, "ok", None)
    assert dump_body(row, matrices) == {"dump_id": "d-1", "material": "coke", "stock_line_m": 1.4,
                                        "batch_mass_kg": 8800.0, "matrix": matrices["coke"]}


def test_rows_that_cannot_be_sent_say_why_and_the_rest_are_kept(tmp_path):
    path = write(tmp_path, HEADER + ",d-1,coke,,8800,,client\n0,,coke,1.4,8800,,client\n0,d-3,coke,1.4x,8800,,client\n"
                                    '0,d-4,ore,1.4,36000,"42,40/3",client\nabc,d-5,ore,1.4,36000,,client\n'
                                    "0,d-6,coke,nan,8800,,422\n0,d-7,coke,-inf,8800,,422\n"
                                    "0,d-8,coke,1.4,8800,,client,surplus\n")
    rows = read_trace(path).rows
    assert [r.problem for r in rows[:5] + rows[7:]] == [
        (MISSING_VALUE, "stock_line_m: missing"), (MISSING_VALUE, "dump_id: missing"),
        (UNPARSEABLE, "stock_line_m: not a number: '1.4x'"),
        (UNPARSEABLE, "matrix: 2 angles, 1 ring counts and 2 gears"),
        (UNPARSEABLE, "time_s: not a number: 'abc'"),
        (UNPARSEABLE, "more values than the header has columns: ['surplus']")]
    assert rows[0].time_s is None
    assert math.isnan(rows[5].stock_line_m) and rows[6].stock_line_m == -math.inf
    assert rows[5].problem is None and rows[6].problem is None


@pytest.mark.parametrize("header, missing", [
    ("dump_id,material,stock_line_m,batch_mass_kg\n", "time columns: none"),
    ("time_s,time,dump_id,material,stock_line_m,batch_mass_kg\n", "time columns: time_s, time"),
    ("time_s,dump_id,material,stock_line,batch_mass_kg\n", "missing: stock_line_m, unknown: stock_line"),
    # was read, the second column's 9 m sent as the stock line
    ("time_s,dump_id,material,stock_line_m,batch_mass_kg,stock_line_m\n", "repeated: stock_line_m"),
])
def test_a_malformed_header_is_refused_naming_the_columns(tmp_path, header, missing):
    with pytest.raises(InvalidInput, match=missing):
        read_trace(write(tmp_path, header + "0,x,coke,1.4,8800\n"))


@pytest.mark.parametrize("separator, named", [(";", "semicolons"), ("\t", "tabs")])
def test_a_trace_saved_with_another_separator_is_told_to_use_commas(tmp_path, separator, named):
    """A spreadsheet in a locale with a decimal comma saves "CSV" with semicolons: was refused as one unknown
    column ``time_s;dump_id;...``."""
    text = separator.join(("time_s", "dump_id", "material", "stock_line_m", "batch_mass_kg")) + "\n0;x;coke;1,4;8800\n"
    with pytest.raises(InvalidInput, match=f"trace.csv: the header is one column that holds {named}: save the trace "
                                           "as CSV with commas between the columns"):
        read_trace(write(tmp_path, text))


def test_an_unknown_expectation_is_refused(tmp_path):
    with pytest.raises(InvalidInput, match=r"trace.csv:2.expect"):
        read_trace(write(tmp_path, HEADER + "0,x,coke,1.4,8800,,500\n"))


def test_an_empty_or_missing_trace_is_refused(tmp_path):
    with pytest.raises(InvalidInput, match="empty"):
        read_trace(write(tmp_path, "# nothing\n"))
    with pytest.raises(InvalidInput, match="the trace has a header but no rows"):  # was replayed: 0 rows, status 0
        read_trace(write(tmp_path, HEADER))
    with pytest.raises(InvalidInput, match="the trace does not exist"):
        read_trace(tmp_path / "absent.csv")


@pytest.mark.parametrize("expect, kind, expected", [
    ("ok", ACCEPTED, True), ("ok", "http_422", False), ("422", "http_422", True), ("422", ACCEPTED, False),
    ("409", "http_422", False), ("client", MISSING_VALUE, True), ("client", UNPARSEABLE, True),
    ("client", "http_422", False), ("ok", INVALID_ANSWER, False), ("422", UNCLEAR_REFUSAL, False),
])
def test_an_outcome_is_expected_only_when_it_is_what_the_trace_says(expect, kind, expected):
    assert is_expected(expect, kind) is expected


def test_non_finite_numbers_are_found_wherever_they_are():
    answer = json.loads('{"a": 1.0, "b": [2, NaN, {"c": Infinity}], "d": {"e": -Infinity, "f": null}}')
    assert non_finite_paths(answer) == ["$.b[1]", "$.b[2].c", "$.d.e"]
    assert non_finite_paths({"gears": [{"corrected_angle_deg": 41.9}]}) == []


def _row(matrix=None, material="ore"):
    return TraceRow("t.csv", 2, 0.0, None, "d-1", material, 1.5, 36000.0, matrix, "ok", None)


BODY = {"matrix": [{"gear": 9, "angle_deg": 42.0, "rings": 3}, {"gear": 8, "angle_deg": 40.0, "rings": 3}]}


def _gear(material, gear, corrected):
    return {"material": material, "gear": gear, "angle_deg": 42.0, "corrected_angle_deg": corrected, "status": "ok"}


def test_an_answer_with_a_corrected_angle_for_every_gear_is_accepted():
    answer = {"gears": [_gear("ore", 9, 41.6), _gear("ore", 8, 39.6)], "ratio_profile": None}
    kind, reason, gears = check_answer(_row(), BODY, 201, answer)
    assert (kind, reason) == (ACCEPTED, "")
    assert gears == [{"gear": 9, "angle_deg": 42.0, "corrected_angle_deg": 41.6, "status": "ok"},
                     {"gear": 8, "angle_deg": 40.0, "corrected_angle_deg": 39.6, "status": "ok"}]


@pytest.mark.parametrize("answer, words", [
    ({"gears": [_gear("ore", 9, 41.6)]}, "answered [9]"),
    ({"gears": [_gear("ore", 9, 41.6), _gear("ore", 8, None)]}, "without a corrected angle [8]"),
    ({"gears": [_gear("ore", 9, 41.6), _gear("ore", 8, 39.0), _gear("ore", 7, 37.0)]}, "answered [7, 8, 9]"),
    ({"gears": [_gear("ore", 9, 41.6), _gear("ore", 8, math.nan)]}, "non-finite numbers at $.gears[1]"),
    ({"result": "fine"}, "no gears"),
    ("<html>ok</html>", "no gears"),
])
def test_an_answer_without_every_gear_or_with_a_nan_is_invalid(answer, words):
    kind, reason, gears = check_answer(_row(), BODY, 201, answer)
    assert kind == INVALID_ANSWER and words in reason and gears == []


def test_refusals_are_judged_by_status_and_must_say_why():
    detail = {"detail": [{"field": "stock_line_m", "reason": "Input should be a finite number", "type": "x",
                          "loc": ["body", "stock_line_m"]}]}
    assert check_answer(_row(), BODY, 422, detail) == ("http_422", "stock_line_m: Input should be a finite number", [])
    assert check_answer(_row(), BODY, 409, {"detail": "dump d-1 was logged with another body"})[:2] == (
        "http_409", "dump d-1 was logged with another body")
    assert check_answer(_row(), BODY, 422, {})[0] == UNCLEAR_REFUSAL
    assert check_answer(_row(), BODY, 500, "Internal Server Error")[:2] == ("http_500", "Internal Server Error")


def test_refusal_reasons_read_fastapi_and_plain_bodies():
    assert refusal_reason({"detail": [{"loc": ["body", "matrix", 0, "rings"], "msg": "too small"}]}) == \
        "body.matrix.0.rings: too small"
    assert refusal_reason([{"reason": "a"}, {"reason": "b"}]) == "a; b"
    assert refusal_reason({"error": "x"}) == '{"error": "x"}'
    assert refusal_reason(None) == ""


def _outcome(kind, expected, latency=None, stock_line=1.4, gears=(), material="ore"):
    return Outcome("t.csv", 2, "d", material, stock_line, 0.0, "ok", kind, expected, latency_s=latency,
                   gears=list(gears))


def test_the_report_counts_errors_by_kind_and_expectation():
    report = Report(["t.csv"], [_outcome(ACCEPTED, True), _outcome("http_422", True), _outcome("http_422", False),
                                _outcome(MISSING_VALUE, True), _outcome(ACCEPTED, False)])
    assert report.errors_by_kind() == {MISSING_VALUE: {"expected": 1, "unexpected": 0},
                                       "http_422": {"expected": 1, "unexpected": 1}}
    assert not report.ok and len(report.accepted) == 2
    assert Report(["t.csv"], [_outcome(ACCEPTED, True), _outcome("http_409", True)]).ok


def test_latency_percentiles_are_those_of_the_requests_sent():
    outcomes = [_outcome(ACCEPTED, True, latency=ms / 1000) for ms in range(1, 101)] + [_outcome(MISSING_VALUE, True)]
    latency = Report(["t.csv"], outcomes).latency_ms()
    assert latency["requests"] == 100
    # numpy's linear interpolation over 1..100 ms: p50 = 50.5, p95 = 95.05, p99 = 99.01
    assert latency["p50"] == pytest.approx(50.5) and latency["p95"] == pytest.approx(95.05)
    assert latency["p99"] == pytest.approx(99.01)
    assert Report([], []).latency_ms() == {"requests": 0, "p50": None, "p95": None, "p99": None}


def test_corrected_angles_are_tabled_per_material_matrix_and_stock_line_bin():
    def gears(a9, a8):
        return [{"gear": 9, "angle_deg": 42.0, "corrected_angle_deg": a9}, {"gear": 8, "angle_deg": 40.0,
                                                                          "corrected_angle_deg": a8}]
    report = Report(["t.csv"], [_outcome(ACCEPTED, True, stock_line=1.38, gears=gears(42.1, 40.1)),
                                _outcome(ACCEPTED, True, stock_line=1.42, gears=gears(41.9, 39.9)),
                                _outcome(ACCEPTED, True, stock_line=2.96, gears=gears(35.0, 33.0)),
                                _outcome("http_422", True, stock_line=1.4)])
    (table,) = report.angles_by_stock_line()
    assert table["material"] == "ore" and table["nominal_angle_deg"] == {"9": 42.0, "8": 40.0}
    assert [(b["stock_line_m"], b["dumps"]) for b in table["bins"]] == [(1.4, 2), (3.0, 1)]
    assert table["bins"][0]["corrected_angle_deg"] == pytest.approx({"9": 42.0, "8": 40.0})


def test_the_report_is_strict_json_even_for_a_nan_stock_line():
    report = Report(["t.csv"], [_outcome("http_422", True, stock_line=math.nan)])
    data = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert data["outcomes"][0]["stock_line_m"] is None and data["ok"] is True


def test_a_matrix_without_gear_numbers_takes_the_furnaces_own(tmp_path):
    path = write(tmp_path, HEADER + '0,g-1,ore,1.4,36000,"42,40/3,3",ok\n')
    assert [g["gear"] for g in read_trace(path).rows[0].matrix] == [9, 8]
    assert [g["gear"] for g in read_trace(path, (11, 10, 9)).rows[0].matrix] == [11, 10]


def _service(handler) -> httpx.Client:
    return httpx.Client(transport=httpx.MockTransport(handler), base_url="http://service")


@pytest.mark.parametrize("speed", [1.0, 1e-300])
def test_a_pace_longer_than_a_year_is_refused_before_anything_is_sent(tmp_path, speed):
    """Was OverflowError (timestamp out of range for platform time_t) after the first dump."""
    trace = read_trace(write(tmp_path, HEADER + "0,p-1,coke,1.4,8800,,ok\n1e10,p-2,coke,1.4,8800,,ok\n"))
    client = _service(lambda request: pytest.fail(f"{request.url} was sent"))
    with pytest.raises(InvalidInput, match=r"^--speed: the traces span 1e\+10 s: .* more than a year"):
        Replayer(client, {}, speed).play([trace])


def test_a_service_that_accepts_a_nan_stock_line_gives_an_invalid_answer_not_a_crash(tmp_path):
    """Was ValueError (cannot convert float NaN to integer) as the summary binned the stock lines."""
    def accept(request):
        body = json.loads(request.content)
        return httpx.Response(201, json={"gears": [_gear(body["material"], g["gear"], 40.0) for g in body["matrix"]]})

    trace = read_trace(write(tmp_path, HEADER + "0,n-1,coke,nan,8800,,422\n1,n-2,coke,1.4,8800,,ok\n"))
    report = Replayer(_service(accept), furnace_matrices(default_furnace())).play([trace])
    assert [(o.kind, o.expected) for o in report.outcomes] == [(INVALID_ANSWER, False), (ACCEPTED, True)]
    assert report.outcomes[0].reason == "HTTP 201 to non-finite numbers at $.stock_line_m"
    assert "UNEXPECTED trace.csv:2 n-1 (expect 422) invalid_answer" in summary(report)


def test_a_trace_name_with_dollars_is_drawn_as_typed():
    """Was a traceback (ParseSyntaxException) as the figure was drawn."""
    outcome = _outcome(ACCEPTED, True, gears=[{"gear": 9, "angle_deg": 42.0, "corrected_angle_deg": 41.5}])
    outcome.trace = r"run $\frac{1}$.csv"
    figure = replay_figure(Report([outcome.trace], [outcome]))
    drawn(figure)
    (name,) = figure.axes[0].texts
    assert not cbook.is_math_text(name.get_text()) and name.get_text().replace(r"\$", "$") == outcome.trace


class _NotTheService(http.server.BaseHTTPRequestHandler):
    """Another web server on the rig's port: an HTML 404 page for a dump, plain text for a stock line of 2 m."""

    def do_POST(self):
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        if body["stock_line_m"] == 2.0:
            self._answer(502, "text/plain", "Bad   gateway\n" + "upstream " * 100)
        else:
            self._answer(404, "text/html", "<!DOCTYPE html>\n<html><head><TITLE>404\n Not Found</TITLE></head>"
                                           "<body>" + "<p>not here</p>\n" * 200 + "</body></html>")

    def _answer(self, status: int, kind: str, text: str):
        data = text.encode()
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args):
        pass


def test_an_answer_from_another_web_server_is_one_line_naming_the_likely_cause(tmp_path):
    """An HTML page was echoed whole, 3,000 characters over many lines, into the row's reason."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _NotTheService)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    trace = read_trace(write(tmp_path, HEADER + "0,h-1,coke,1.4,8800,,ok\n1,h-2,coke,2.0,8800,,ok\n"))
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{server.server_address[1]}") as client:
            report = Replayer(client, furnace_matrices(default_furnace())).play([trace])
    finally:
        server.shutdown()
        server.server_close()
    html, text = report.outcomes
    assert html.kind == "http_404"
    assert html.reason == "an HTML page ('404 Not Found') instead of the service's JSON: is --url the burden service?"
    assert text.kind == "http_502" and text.reason.startswith("Bad gateway upstream upstream")
    assert 290 < len(text.reason) <= 300 and "\n" not in text.reason
