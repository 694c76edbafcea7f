"""What the CLI echoes of a value the user gave: at most its first characters and its length, with the
characters a terminal would act on (ESC, a carriage return) escaped, in an error as in a table."""

from __future__ import annotations

import subprocess

import pytest
import typer

from burden.model.errors import ECHO_LIMIT, NAME_ECHO_LIMIT
from burden.service import plots
from burden.service.bench.server import burden_command
from burden.service.cli import options
from tests.paper import furnace_file
from tests.service.raw_http import refusing_port
from tests.service.test_api_start import START_TIMEOUT_S

LONG = "x" * 60_000
CUT = f"'{'x' * ECHO_LIMIT}'... (60,000 characters)"
LONG_PATH = "/tmp/" + LONG
NAME_CUT = f"{LONG_PATH[:NAME_ECHO_LIMIT]}... (60,005 characters)"
SHORT_MESSAGE = 600
"""Characters an error echoing a 60,000-character value stays under."""


def burden(*args) -> subprocess.CompletedProcess:
    return subprocess.run(burden_command() + [str(a) for a in args], capture_output=True, text=True,
                          timeout=START_TIMEOUT_S, check=False)


def assert_refused_in_one_short_line(done: subprocess.CompletedProcess, *words: str):
    assert (done.returncode, done.stdout) == (2, ""), done.stderr[:SHORT_MESSAGE]
    assert done.stderr.startswith("error: ") and done.stderr.count("\n") == 1, done.stderr[:SHORT_MESSAGE]
    assert len(done.stderr) < SHORT_MESSAGE, done.stderr[:SHORT_MESSAGE]
    for word in words:
        assert word in done.stderr, done.stderr


@pytest.mark.parametrize(("args", "words"), [
    (["trajectory", "--material", LONG], ["error: --material: unknown value ", CUT, "valid values are"]),
    (["trajectory", "--preset", LONG], ["error: --preset: unknown value ", CUT]),
    (["trajectory", "--angles", LONG], ["error: --angles: expected comma-separated numbers", CUT]),
    (["trajectory", "--effect", LONG], ["error: --effect: expected key=value, got ", CUT]),
    (["correct", "--stock-lines", LONG], ["error: --stock-lines: expected START:STOP:STEP", CUT]),
    (["correct", "--stock-line", "3", "--correction", LONG], ["error: --correction: unknown value ", CUT]),
    (["correct", "--stock-line", "3", "--plot", f"figure.{LONG}"],
     ["error: --plot: cannot draw a .xxx", "... (60,001 characters) file"]),
    (["correct", "--stock-line", "3", "--ore", "42/3/" + "9" * 4000],
     ["error: --ore, entry 1 (gear): gear ", "9" * ECHO_LIMIT + "... (4,000 characters) is not one of"]),
    (["correct", "--stock-line", "3", "--ore", f"{'30,' * 4999}30/{'1,' * 4999}1/{'9,' * 4999}9"],
     ["error: --ore: repeats gear number 9: give each gear once"]),
    (["bench", "accuracy", "--only", LONG], ["error: --only: unknown knob ", CUT]),
    (["bench", "speed", "--previous", LONG], ["error: --previous: ", CUT, "is not a program"]),
])
def test_a_long_value_is_echoed_as_its_first_characters_and_its_length(args, words):
    """Each was written back in full: a 60,000-character line."""
    assert_refused_in_one_short_line(burden(*args), *words)


def test_a_long_furnace_path_is_echoed_as_its_first_characters_and_its_length():
    assert_refused_in_one_short_line(burden("correct", "--stock-line", "3", "--furnace", LONG_PATH),
                                     f"error: --furnace: {NAME_CUT} cannot be reached")


def test_a_long_value_in_the_furnace_file_is_echoed_as_its_first_characters_and_its_length(tmp_path):
    path = furnace_file(tmp_path / "furnace.toml", ('correction = "eq12"', f'correction = "{LONG}"'))
    assert_refused_in_one_short_line(burden("correct", "--stock-line", "3", "--furnace", path),
                                     "error: --furnace: 1 problem(s): charging.correction: unknown value ", CUT)


@pytest.mark.parametrize(("old", "new", "words"), [
    ("[charging]", f"[charging]\n{LONG} = 1",
     [f"charging.{LONG[:NAME_ECHO_LIMIT - 9]}... (60,009 characters): is not a known key; known keys: "]),
    ("[materials.coke]", f"[materials.{LONG}]",
     ["charging.sequence: unknown value 'coke'; valid values are ore, pellet, sinter, xxx",
      "... (60,000 characters)\n"]),
])
def test_a_long_key_of_the_furnace_file_is_echoed_as_its_first_characters_and_its_length(tmp_path, old, new, words):
    path = furnace_file(tmp_path / "furnace.toml", (old, new))
    assert_refused_in_one_short_line(burden("correct", "--stock-line", "3", "--furnace", path),
                                     "error: --furnace: 1 problem(s): ", *words)


def test_a_long_trace_name_and_url_are_echoed_as_their_first_characters_and_their_length(tmp_path):
    with refusing_port() as port:
        assert_refused_in_one_short_line(burden("replay", LONG_PATH, "--url", f"http://127.0.0.1:{port}"),
                                         f"error: {NAME_CUT}: the trace cannot be reached")
    assert_refused_in_one_short_line(burden("replay", "trace.csv", "--url", LONG),
                                     "error: --url: expected the service's base URL", CUT)
    assert_refused_in_one_short_line(burden("replay", "trace.csv", "--url", "http://[::1" + LONG),
                                     "error: --url: 'http://[::1xxx", "is not a URL: Invalid port: ")


@pytest.mark.parametrize(("args", "words"), [
    (["trajectory", "--material", "\x1b[2J\rsinter"], ["error: --material: unknown value '\\x1b[2J\\rsinter'"]),
    (["correct", "--stock-line", "3", "--csv", "\x1b[2J\r/table.csv"],
     ["error: --csv: the folder \\x1b[2J\\r does not exist"]),
    (["correct", "--stock-line", "3", "--furnace", "\x1b]0;title\x07.toml"],
     ["error: --furnace: \\x1b]0;title\\x07.toml does not exist"]),
])
def test_a_control_character_in_an_error_is_escaped(args, words):
    """An escape sequence reached the terminal: it could clear the screen or retitle the window."""
    done = burden(*args)
    assert_refused_in_one_short_line(done, *words)
    assert not any(c in done.stderr for c in "\x1b\r\x07"), repr(done.stderr)


@pytest.mark.parametrize(("old", "new", "key"), [
    ('name = "1080 m3 blast furnace (Chen et al.)"', 'name = "BF\\u001b[2J 3"', "name"),
    ("[materials.coke]", '[materials."co\\u001bke"]', "materials.co\\x1bke"),
])
def test_a_furnace_file_naming_something_with_a_control_character_is_refused(tmp_path, old, new, key):
    """The furnace's name reached the terminal in every table's heading, a material's in its rows."""
    path = furnace_file(tmp_path / "furnace.toml", (old, new))
    done = burden("trajectory", "--furnace", path)
    assert_refused_in_one_short_line(done, f"error: --furnace: 1 problem(s): {key}: holds the control character "
                                           "U+001B: give the name as plain text")
    assert "\x1b" not in done.stderr


def test_a_file_name_written_to_is_printed_escaped(tmp_path):
    plot = tmp_path / "a\x1b[2Jb.png"
    done = burden("correct", "--stock-line", "3", "--plot", plot)
    assert (done.returncode, done.stderr) == (0, ""), done.stderr
    assert done.stdout.splitlines()[-1] == f"plot written to {tmp_path}/a\\x1b[2Jb.png"
    assert "\x1b" not in done.stdout and plot.exists()


def test_a_replay_summary_prints_a_trace_name_and_a_dump_id_escaped(tmp_path):
    """A dump id or a trace name with an escape sequence reached the terminal in the rows with errors."""
    trace = tmp_path / "t\x1b[2J.csv"
    trace.write_text("time_s,dump_id,material,stock_line_m,batch_mass_kg,expect\n"
                     "0,\x1b]0;x\x07d-1,coke,,8800,client\n")
    with refusing_port() as port:
        done = burden("replay", trace, "--url", f"http://127.0.0.1:{port}", "--furnace",
                      furnace_file(tmp_path / "furnace.toml"))
    assert (done.returncode, done.stderr) == (0, ""), done.stderr
    assert "  expected   t\\x1b[2J.csv:2 \\x1b]0;x\\x07d-1 (expect client) client:missing_value: " in done.stdout
    assert not any(c in done.stdout for c in "\x1b\x07"), repr(done.stdout)


def test_a_name_in_a_figure_is_drawn_escaped():
    """matplotlib has no glyph for an ESC: the name would be drawn with a gap, or a box."""
    assert plots.literal("t\x1b[2J $5") == "t\\x1b[2J \\$5"


def test_an_error_that_quotes_a_log_keeps_its_line_ends_and_escapes_the_rest(capsys):
    """``bench speed --previous``'s "did not become ready; its log:" quotes the program's lines: each on
    its own line, an ESC in one escaped."""
    with pytest.raises(typer.Exit) as ended:
        options.fail("x serve: did not become ready; its log:\nerror: no serve\n\x1b[2Jgone")
    assert ended.value.exit_code == 2
    assert capsys.readouterr().err == "error: x serve: did not become ready; its log:\nerror: no serve\n\\x1b[2Jgone\n"
