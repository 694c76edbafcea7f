"""The CLI never ends in a traceback: each bad input is ``error: <what>: <why>`` and exit status 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess

import httpx
import pytest
from typer.testing import CliRunner

from burden.service.bench.server import burden_command, running_server
from burden.service.cli import app
from tests.paper import furnace_file
from tests.service.raw_http import refusing_port
from tests.service.test_api_start import NO_FILES, START_TIMEOUT_S, assert_refused

HEADER = "time_s,dump_id,material,stock_line_m,batch_mass_kg\n"


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def burden(*args, **popen) -> subprocess.CompletedProcess:
    """A real ``burden`` process: one that waits on a named pipe fails its timeout, where the same
    command in-process would hang the test run. ``popen`` overrides how it is started (its
    ``stdout``: a pipe by default)."""
    return subprocess.run(burden_command() + [str(a) for a in args],
                          **{"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, **popen}, text=True,
                          timeout=START_TIMEOUT_S, check=False)


def refused(result, *words):
    assert result.exit_code == 2, result.output
    assert result.output.startswith("error: ") and "Traceback" not in result.output, result.output
    for word in words:
        assert word in result.output, result.output
    return result.output


@pytest.mark.parametrize("value", ["nan", "abc", "inf", "1" + "0" * 400, "1" + "0" * 5000],
                         ids=["nan", "abc", "inf", "401 digits", "5001 digits"])  # 5001: a traceback of json's
@pytest.mark.parametrize("command", [["correct", "--stock-line", "3"], ["trajectory"], ["charge", "--stock-line", "3"]])
def test_a_constant_k_that_is_no_number_in_range_is_refused(command, value):
    refused(run(*command, "--effect", "attenuation=constant", "--effect", f"constant_k={value}"),
            "error: --effect constant_k: ")


@pytest.mark.parametrize("command", [["correct", "--stock-line", "3"], ["trajectory"], ["charge", "--stock-line", "3"]])
def test_an_effect_given_twice_is_refused_not_settled_by_order(command):
    refused(run(*command, "--effect", "coriolis=true", "--effect", " coriolis=false"),
            "error: --effect: 'coriolis' is given twice; give each effect once")


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("cli-errors")) as server:
        yield server


def trace(tmp_path, text: str | bytes):
    path = tmp_path / "trace.csv"
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    return path


def test_a_trace_that_is_not_utf8_is_refused(tmp_path):
    path = trace(tmp_path, (HEADER + "0,caf\xe9,coke,1.4,8800\n").encode("latin-1"))
    with refusing_port() as port:
        refused(run("replay", path, "--url", f"http://127.0.0.1:{port}"), str(path), "not UTF-8")


def test_a_field_over_the_csv_limit_is_refused_naming_its_line(tmp_path):
    path = trace(tmp_path, HEADER + "0,a,coke,1.4,8800\n" + "1,b,coke,1.4," + "9" * 131_073 + "\n")
    with refusing_port() as port:
        refused(run("replay", path, "--url", f"http://127.0.0.1:{port}"), f"{path}:3", "field limit")


@pytest.mark.parametrize("time_s", ["1e308", "inf", "-inf", "nan"])
def test_a_time_off_any_clock_is_a_row_that_cannot_be_sent_and_the_replay_goes_on(served, tmp_path, time_s):
    """Was a refusal of the whole trace before anything was sent, where a time of ``abc`` is one row's.
    The log of dumps says what was sent: a request's log line is written just after its answer, so it
    may still be on its way when the replay ends."""
    path = trace(tmp_path, HEADER.replace("\n", ",expect\n") + f"0,t-1-{time_s},coke,1.4,8800,ok\n"
                 f"{time_s},t-2,coke,1.4,8800,client\n5,t-3-{time_s},coke,1.4,8800,ok\n")
    done = run("replay", path, "--url", served.url)
    assert done.exit_code == 0 and "Traceback" not in done.output, done.output
    assert "time_s: must be a finite number of seconds within +-1e+10" in done.output
    for dump_id, status in ((f"t-1-{time_s}", 200), ("t-2", 404), (f"t-3-{time_s}", 200)):
        assert httpx.get(f"{served.url}/v1/dumps/{dump_id}").status_code == status, dump_id


@pytest.mark.parametrize("option", ["--report", "--plot"])
@pytest.mark.parametrize("where", ["missing/out", "."])
def test_an_output_that_cannot_be_written_is_refused_before_any_dump_is_sent(served, tmp_path, option, where):
    path = trace(tmp_path, HEADER + "0,o-1,coke,1.4,8800\n")
    refused(run("replay", path, "--url", served.url, option, tmp_path / where), option)
    assert httpx.get(f"{served.url}/v1/dumps/o-1").status_code == 404


@pytest.mark.parametrize("where", NO_FILES)
def test_a_furnace_file_that_is_no_file_to_read_is_refused_naming_the_option(tmp_path, where):
    """Was "error: furnace_file: cannot read X: [Errno 40] ...: 'X'" (a loop of links), and the
    command waited for ever on a named pipe."""
    make, words = NO_FILES[where]
    done = burden("correct", "--stock-line", "3", "--furnace", make(tmp_path))
    assert_refused(done, "error: --furnace: ", *words)
    assert "error: furnace_file" not in done.stderr and "Errno" not in done.stderr


@pytest.mark.parametrize("command", [["trajectory"], ["charge", "--stock-line", "3"],
                                     ["replay", "trace.csv", "--url", "http://127.0.0.1:1"]])
def test_every_command_taking_a_furnace_file_names_the_option(tmp_path, command):
    make, words = NO_FILES["a named pipe"]
    assert_refused(burden(*command, "--furnace", make(tmp_path)), "error: --furnace: ", *words)


@pytest.mark.parametrize("where", NO_FILES)
def test_a_trace_that_is_no_file_to_read_is_refused_before_anything_is_sent(tmp_path, where):
    """A named pipe as a trace held burden replay for ever; /dev/null was "the trace is empty"."""
    make, words = NO_FILES[where]
    path = make(tmp_path)
    with refusing_port() as port:
        done = burden("replay", path, "--url", f"http://127.0.0.1:{port}")
    assert_refused(done, f"error: {path}: ", *(w.replace(str(path), "the trace") for w in words))


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full, a device every write to fails")
@pytest.mark.parametrize("command", [["correct", "--stock-line", "3"], ["trajectory", "--json"], ["--help"]])
def test_a_full_standard_output_is_an_error_not_a_traceback(command):
    """Was a traceback (OSError: [Errno 28] No space left on device) and status 1."""
    with open("/dev/full", "w") as full:
        done = burden(*command, stdout=full)
    assert (done.returncode, done.stderr) == (2, "error: standard output: cannot write: No space left on device\n")


def test_a_closed_standard_output_is_an_error_not_a_result_lost_with_status_0():
    done = burden("correct", "--stock-line", "3", preexec_fn=lambda: os.close(1))
    assert (done.returncode, done.stderr) == (
        2, "error: standard output: it is closed; redirect it (> file, or > /dev/null) instead\n")


@pytest.mark.parametrize("command", [["correct", "--stock-line", "3"], ["correct", "--stock-line", "3", "--csv", "-"],
                                     ["trajectory", "--json"], ["--help"]])
def test_a_reader_that_went_away_ends_the_command_quietly_as_sigpipe_does(command):
    """Was status 1, which burden replay gives to rows not as expected; now as `cat` or `grep` end."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # as `| head -1` does, gone before the table is printed, whatever the timing
    try:
        done = burden(*command, stdout=write_end)
    finally:
        os.close(write_end)
    assert (done.returncode, done.stderr) == (-signal.SIGPIPE, "")


@pytest.mark.parametrize(("option", "value", "words"), [
    ("--url", "http://[::1", ["'http://[::1' is not a URL"]),
    ("--url", "ftp://127.0.0.1", ["expected the service's base URL"]),
    ("--api-key", "clé", ["printable ASCII"]),
    ("--api-key", "key\nX-Other: 1", ["printable ASCII"]),
])
def test_a_url_or_key_that_http_cannot_carry_is_refused_naming_it(tmp_path, option, value, words):
    """Were tracebacks: httpx.InvalidURL, and UnicodeEncodeError as the key was sent."""
    path = trace(tmp_path, HEADER + "0,u-1,coke,1.4,8800\n")
    with refusing_port() as port:
        given = {"--url": f"http://127.0.0.1:{port}", option: value}
        refused(run("replay", path, *[word for pair in given.items() for word in pair]), f"error: {option}: ", *words)


def test_a_pace_that_would_last_more_than_a_year_is_refused_naming_speed(tmp_path):
    """Waited 115 days between the two dumps."""
    path = trace(tmp_path, HEADER + "0,s-1,coke,1.4,8800\n3600,s-2,coke,1.4,8800\n")
    with refusing_port() as port:
        refused(run("replay", path, "--url", f"http://127.0.0.1:{port}", "--speed", "0.0001", "--furnace",
                    furnace_file(tmp_path / "furnace.toml")), "error: --speed: ", "more than a year")


@pytest.mark.parametrize(("args", "stderr"), [
    (["trajectory", "--angles", "30,nan"], "error: --angles: angle 2 is nan; give finite angles in degrees\n"),
    (["correct", "--stock-line", "3", "--ore", "40,-inf/3,3"],
     "error: --ore: angle 2 is -inf; give finite angles in degrees\n"),
    (["trajectory", "--angles", ","], "error: --angles: expected at least one angle in degrees\n"),
    (["trajectory", "--angles", "20,,30"],  # was read as 20,30
     "error: --angles: angle 2 is empty: give one number of degrees between each pair of commas\n"),
    (["correct", "--stock-line", "3", "--ore", "42,,40/3,3"],
     "error: --ore: angle 2 is empty: give one number of degrees between each pair of commas\n"),
    (["trajectory", "--angles", "20,-5"],
     "error: --angles: angle 2 is -5 deg; chute angles from the vertical lie in [0, 90] deg\n"),
    (["correct", "--stock-line", "3", "--ore", "-5/3"],
     "error: --ore, entry 1 (angle): must lie in [0, 90] deg, got -5\n"),
    (["correct", "--stock-line", "3", "--ore", "42,40/3,,3"],  # was "rings and gears must be integers"
     "error: --ore, entry 2 (rings): must be an integer, got ''\n"),
    (["correct", "--stock-line", "3", "--coke", "42,40/3,3/9,x"], ("error: --coke, entry 2 (gear): must be an "
                                                                  "integer, got 'x'\n")),
])
def test_an_angle_or_an_entry_of_a_matrix_that_is_wrong_is_named_by_its_place(args, stderr):
    """Was "expected at least one finite angle in degrees", with a finite angle given."""
    done = burden(*args)
    assert (done.returncode, done.stdout, done.stderr) == (2, "", stderr)


@pytest.mark.parametrize("port", [0, 99999])
def test_a_url_with_a_port_no_socket_takes_is_refused_naming_it(tmp_path, port):
    """Was "--url: cannot read the furnace's matrices ...: [Errno 111] Connection refused"."""
    done = burden("replay", trace(tmp_path, HEADER + "0,p-1,coke,1.4,8800\n"), "--url", f"http://127.0.0.1:{port}")
    assert (done.returncode, done.stdout, done.stderr) == (
        2, "", f"error: --url: port {port} is not one of 1-65535; give the port burden serve listens on\n")


@pytest.mark.parametrize("nested", ["[" * 100_000 + "]" * 100_000, "{b = " * 5000 + "1" + "}" * 5000])
def test_a_furnace_file_nested_too_deep_to_read_is_refused_naming_the_option(tmp_path, nested):
    """Was a traceback (RecursionError) and status 1."""
    path = tmp_path / "deep.toml"
    path.write_text(f"a = {nested}\n")
    done = burden("correct", "--stock-line", "3", "--furnace", path)
    reason = "its arrays or tables nest too deep to read; a furnace file nests a few levels"
    assert (done.returncode, done.stdout, done.stderr) == (2, "", f"error: --furnace: cannot read {path}: {reason}\n")


def test_more_stock_lines_than_a_table_holds_are_refused_naming_the_options():
    """Was "error: stock_lines: ...", the model's name, when --stock-line was repeated past the limit."""
    done = burden("correct", *["--stock-line", "3"] * 1001)
    assert (done.returncode, done.stdout, done.stderr) == (
        2, "", "error: --stock-line or --stock-lines: must hold 1 to 1000 stock lines\n")


@pytest.mark.parametrize("expect", ["\u00b2", "\u0664\u0660\u0660"])  # a superscript 2; 400 in Arabic-Indic digits
def test_an_expected_status_in_digits_other_than_ascii_is_refused_naming_its_line(tmp_path, expect):
    """A superscript was a traceback (ValueError from int(), which str.isdigit had let through)."""
    path = trace(tmp_path, f"{HEADER.rstrip()},expect\n0,e-1,coke,1.4,8800,{expect}\n")
    furnace = furnace_file(tmp_path / "furnace.toml")
    with refusing_port() as port:
        done = burden("replay", path, "--url", f"http://127.0.0.1:{port}", "--furnace", furnace)
    assert (done.returncode, done.stdout, done.stderr) == (
        2, "", f"error: trace.csv:2.expect: must be ok, client or a 4xx status, got '{expect}'\n")


def test_an_expected_status_of_more_digits_than_python_converts_is_refused_naming_its_line(tmp_path):
    """Was a ValueError traceback: int() of its 5,001 digits, which a 4xx status (three) never has."""
    path = trace(tmp_path, f"{HEADER.rstrip()},expect\n0,e-1,coke,1.4,8800,4{'0' * 5000}\n")
    done = burden("replay", path, "--url", "http://127.0.0.1:9")
    assert (done.returncode, done.stdout) == (2, "")
    shown = f"'4{'0' * 39}'... (5,001 characters)"
    assert done.stderr == f"error: trace.csv:2.expect: must be ok, client or a 4xx status, got {shown}\n"


def test_an_effect_of_null_is_echoed_as_typed():
    """Was "unknown value None": JSON's null, which no one typed."""
    done = burden("trajectory", "--effect", "chute_rotation=null")
    assert (done.returncode, done.stdout, done.stderr) == (
        2, "", "error: --effect chute_rotation: unknown value 'null'; valid values are off, paper, physical\n")


def test_an_effect_in_json_quotes_is_still_read():
    done = burden("trajectory", "--angles", "30", "--effect", 'landing="surface"', "--json")
    assert (done.returncode, done.stderr) == (0, ""), done.stderr
    assert json.loads(done.stdout)["diagnostics"]["models"]["landing"] == "surface"
