"""Output files of the CLI: refused up front when they cannot be written or drawn, written in the format
their extension names, and a failure while writing is still ``error: <option>: ...`` with exit status 2."""

from __future__ import annotations

import errno
import importlib
import os
import shutil
import stat
from importlib import resources
from pathlib import Path

import httpx
import pytest
from matplotlib.figure import Figure

from burden.model.errors import BurdenError
from burden.model.furnace_file import DEFAULT_FURNACE
from burden.service import plots
from burden.service.bench.accuracy import STUDIES
from burden.service.bench.server import running_server
from burden.service.cli import options
from tests.service.raw_http import refusing_port
from tests.service.test_cli_errors import HEADER, burden, refused, run

PNG, PDF, SVG = b"\x89PNG\r\n\x1a\n", b"%PDF-", b"<?xml"
KERNEL = ["/sys", "/proc"]
"""Folders the kernel refuses new files in, even to root (which permission bits do not stop)."""


def no_work(monkeypatch, module: str, name: str):
    """Replace ``name`` in the command module ``module`` by a function that fails the test if called."""
    def called(*args, **kwargs):
        raise AssertionError(f"{name} ran although the output had been refused")

    monkeypatch.setattr(importlib.import_module(f"burden.service.cli.{module}"), name, called)


FILE_OPTIONS = [
    (["correct", "--stock-line", "3"], "--plot", "a.png", "model_commands"),
    (["correct", "--stock-line", "3"], "--csv", "a.csv", "model_commands"),
    (["correct", "--stock-line", "2", "--stock-line", "3"], "--csv", "a.csv", "model_commands"),
    (["correct", "--stock-lines", "1.4:2.0:0.2"], "--plot", "a.pdf", "model_commands"),
    (["charge", "--stock-line", "3"], "--plot", "a.png", "charge"),
]


@pytest.mark.parametrize("folder", KERNEL)
@pytest.mark.parametrize(("command", "option", "name", "module"), FILE_OPTIONS)
def test_an_output_the_kernel_refuses_is_refused_before_any_work(monkeypatch, command, option, name, module,
                                                                 folder):
    no_work(monkeypatch, module, "make_chain")
    refused(run(*command, option, f"{folder}/{name}"), f"error: {option}: cannot write {folder}/{name}: ")


@pytest.mark.parametrize(("command", "option", "name", "module"), FILE_OPTIONS)
def test_an_output_under_a_file_is_refused_naming_it(monkeypatch, tmp_path, command, option, name, module):
    no_work(monkeypatch, module, "make_chain")
    (tmp_path / "file").write_text("")
    refused(run(*command, option, tmp_path / "file" / name),
            f"error: {option}: {tmp_path / 'file'} is a file, not a folder")


def looped(path: Path) -> Path:
    path.symlink_to(path.name)
    return path


OUTPUT_PATHS = {  # an output path that cannot be looked up, and what its refusal says
    "a loop of links for its folder": (lambda tmp: looped(tmp / "out"),
                                       (os.strerror(errno.ELOOP), "fix or remove the link")),
    "a folder's name too long": (lambda tmp: tmp / ("o" * 300), (os.strerror(errno.ENAMETOOLONG), "shorter")),
}


@pytest.mark.parametrize("where", OUTPUT_PATHS)
@pytest.mark.parametrize(("command", "option", "name", "module"), FILE_OPTIONS)
def test_an_output_whose_folder_cannot_be_looked_up_is_refused_with_the_reason(monkeypatch, tmp_path, command,
                                                                             option, name, module, where):
    """A name too long was a traceback (OSError from Path.is_dir, status 1); a loop of symbolic links
    was "the folder ... does not exist"."""
    no_work(monkeypatch, module, "make_chain")
    make, words = OUTPUT_PATHS[where]
    out = refused(run(*command, option, make(tmp_path) / name), f"error: {option}: ", *words)
    assert "does not exist" not in out


@pytest.mark.parametrize(("command", "option", "name", "module"), FILE_OPTIONS)
def test_a_write_that_fails_after_the_checks_is_an_error_not_a_traceback(monkeypatch, command, option, name, module):
    monkeypatch.setattr(options, "_unwritable", lambda path: None)  # what no check can foresee (a full disk)
    refused(run(*command, option, f"/sys/{name}"), f"error: {option}: cannot write /sys/{name}: ")


FULL_DISK = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("failure", [FULL_DISK, KeyboardInterrupt()])
def test_an_output_that_fails_halfway_leaves_the_file_it_replaces_and_nothing_else(tmp_path, failure):
    """A full disk left 64 kB of a PNG in place of the file it was to replace."""
    path = tmp_path / "out.csv"
    path.write_text("old")
    with pytest.raises(BurdenError if failure is FULL_DISK else KeyboardInterrupt):
        with options.writing(path, "--csv") as out:
            out.write(b"half")
            raise failure
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"] and path.read_text() == "old"


def test_a_plot_the_disk_fills_under_is_not_left_behind(monkeypatch, tmp_path):
    def full_disk(figure, out, **kwargs):
        out.write(PNG)
        raise FULL_DISK

    monkeypatch.setattr(Figure, "savefig", full_disk)
    refused(run("correct", "--stock-line", "3", "--plot", tmp_path / "a.png"),
            f"error: --plot: cannot write {tmp_path / 'a.png'}: No space left on device")
    assert not list(tmp_path.iterdir())


def test_a_replaced_output_keeps_its_permissions_and_a_link_stays_a_link(tmp_path):
    target, link = tmp_path / "table.csv", tmp_path / "link.csv"
    target.write_text("old")
    target.chmod(0o640)
    link.symlink_to(target.name)
    assert run("correct", "--stock-line", "3", "--csv", link).exit_code == 0
    assert link.is_symlink() and target.read_text().startswith("stock_line_m,")
    assert stat.S_IMODE(target.stat().st_mode) == 0o640 and sorted(p.name for p in tmp_path.iterdir()) == [
        "link.csv", "table.csv"]


def test_standard_output_as_a_file_is_written_in_place():
    done = burden("correct", "--stock-lines", "1.4:1.8:0.2", "--csv", "/dev/stdout")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("stock_line_m,") and "table written to /dev/stdout" in done.stdout


@pytest.mark.parametrize("args", [["--only", "correction", "--csv", "nodir/a.csv"],
                                  ["--quick", "--only", "trajectory model", "--plot", "/sys/acc.png"],
                                  ["--quick", "--only", "trajectory model", "--plot", "acc.xyz"]])
def test_bench_accuracy_refuses_its_outputs_before_the_run(monkeypatch, args):
    for name in STUDIES:
        monkeypatch.setitem(STUDIES, name, lambda quick: pytest.fail("a study ran although the output was refused"))
    refused(run("bench", "accuracy", *args), f"error: {args[-2]}: ")


@pytest.mark.parametrize("command", [["bench", "speed"], ["bench", "isolation"]])
def test_bench_json_outputs_are_checked_too(command):
    refused(run(*command, "--json", "/sys/b.json"), "error: --json: cannot write /sys/b.json: ")


@pytest.mark.parametrize("command", [["correct", "--stock-line", "3"], ["charge", "--stock-line", "3"],
                                     ["bench", "accuracy"]])
def test_a_plot_extension_matplotlib_cannot_write_is_refused_naming_the_valid_ones(tmp_path, command):
    out = refused(run(*command, "--plot", tmp_path / "a.xyz"), "error: --plot: cannot draw a .xyz file")
    assert all(f".{ext}" in out for ext in ("png", "pdf", "svg"))
    assert not (tmp_path / "a.xyz").exists()


def test_pgf_is_offered_only_where_its_tex_system_is_installed(monkeypatch, tmp_path):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert "pgf" not in plots.file_formats() and {"png", "pdf", "svg"} <= set(plots.file_formats())
    refused(run("correct", "--stock-line", "3", "--plot", tmp_path / "a.pgf"), "cannot draw a .pgf file")


@pytest.mark.parametrize(("command", "name", "magic"), [
    (["charge", "--stock-line", "3"], "charge.pdf", PDF),
    (["correct", "--stock-line", "3"], "correct.SVG", SVG),
    (["correct", "--stock-line", "2", "--stock-line", "3"], "table.pdf", PDF),
    (["correct", "--stock-line", "3"], "no-extension", PNG),
])
def test_a_plot_is_written_in_the_format_of_its_extension_under_the_name_given(tmp_path, command, name, magic):
    out = run(*command, "--plot", tmp_path / name)
    assert out.exit_code == 0, out.output
    assert [p.name for p in tmp_path.iterdir()] == [name]  # nothing appended, no probe left behind
    assert (tmp_path / name).read_bytes().startswith(magic)


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "1e300"])
def test_a_timeout_that_is_no_positive_number_of_seconds_is_refused_naming_it(tmp_path, value):
    (tmp_path / "t.csv").write_text(HEADER + "0,t-1,coke,1.4,8800\n")
    with refusing_port() as port:
        out = refused(run("replay", tmp_path / "t.csv", "--url", f"http://127.0.0.1:{port}", "--timeout", value),
                      "error: --timeout: ")
    assert "--url" not in out


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("output-paths")) as server:
        yield server


def trace(tmp_path, prefix: str):
    path = tmp_path / "trace.csv"
    path.write_text(HEADER + f"0,{prefix}-1,coke,3.0,8800\n")
    return path


def logged(served, prefix: str) -> bool:
    """Whether the trace of ``prefix`` had its dump logged (a request's log line is written just after its
    answer, so the log of dumps is what says whether one was sent)."""
    return httpx.get(f"{served.url}/v1/dumps/{prefix}-1").status_code != 404


@pytest.mark.parametrize(("option", "target"), [("--report", "/sys/r.json"), ("--plot", "/sys/r.png"),
                                                ("--report", "/proc/r.json"), ("--plot", "r.xyz")])
def test_replay_refuses_an_output_before_any_dump_is_posted(served, tmp_path, option, target):
    refused(run("replay", trace(tmp_path, "early"), "--url", served.url, option, target), f"error: {option}: ")
    assert not logged(served, "early")


def test_replay_refuses_an_output_over_its_trace_or_its_other_output_before_any_dump_is_posted(served, tmp_path):
    read = trace(tmp_path, "same")
    refused(run("replay", read, "--url", served.url, "--report", read),
            f"error: --report: {read} is also an input of the command; give each output a file of its own")
    refused(run("replay", read, "--url", served.url, "--report", tmp_path / "r.png", "--plot", tmp_path / "r.png"),
            f"error: --plot: {tmp_path / 'r.png'} is also given to --report")
    assert not logged(served, "same")


@pytest.mark.parametrize("command, first, second, module", [
    (["correct", "--stock-line", "3"], "--plot", "--csv", "model_commands"),
    (["bench", "accuracy", "--quick"], "--csv", "--plot", None),
])
def test_two_outputs_naming_one_file_are_refused_before_any_work(monkeypatch, tmp_path, command, first, second,
                                                                 module):
    if module:
        no_work(monkeypatch, module, "make_chain")
    for name in STUDIES:
        monkeypatch.setitem(STUDIES, name, lambda quick: pytest.fail("a study ran although the output was refused"))
    target, same = tmp_path / "out.png", f"{tmp_path}/./out.png"  # the same file, named otherwise
    refused(run(*command, first, target, second, same), f"error: {second}: ", f"out.png is also given to {first}")
    assert not target.exists()


@pytest.mark.parametrize("command, option, module, name", [
    (["correct", "--stock-line", "3"], "--csv", "model_commands", "f.toml"),
    (["charge", "--stock-line", "3"], "--plot", "charge", "f.png"),  # a furnace file of any name is read
])
def test_an_output_over_the_furnace_file_read_is_refused(monkeypatch, tmp_path, command, option, module, name):
    furnace = tmp_path / name
    text = resources.files("burden.model.data").joinpath(DEFAULT_FURNACE).read_text()
    furnace.write_text(text)
    no_work(monkeypatch, module, "make_chain")
    refused(run(*command, "--furnace", furnace, option, furnace),
            f"error: {option}: {furnace} is also an input of the command")
    assert furnace.read_text() == text


@pytest.mark.parametrize(("option", "name"), [("--report", "r.json"), ("--plot", "r.png")])
def test_replay_that_cannot_write_after_posting_exits_2_not_1(monkeypatch, served, tmp_path, option, name):
    monkeypatch.setattr(options, "_unwritable", lambda path: None)  # what no check can foresee (a full disk)
    out = run("replay", trace(tmp_path, f"late-{name}"), "--url", served.url, option, f"/sys/{name}")
    assert out.exit_code == 2 and "Traceback" not in out.output, out.output
    assert out.output.startswith("replayed 1 trace(s), 1 rows: 1 accepted")
    assert f"error: {option}: cannot write /sys/{name}: " in out.output


def test_replay_draws_its_plot_in_the_format_of_the_extension(served, tmp_path):
    out = run("replay", trace(tmp_path, "svg"), "--url", served.url, "--plot", tmp_path / "r.svg")
    assert out.exit_code == 0, out.output
    assert (tmp_path / "r.svg").read_bytes().startswith(SVG)


@pytest.mark.parametrize("value", ["", "  "])
@pytest.mark.parametrize("args, option", [
    *[(command, option) for command, option, _, _ in FILE_OPTIONS],
    (["correct", "--stock-line", "3"], "--furnace"),
    (["charge", "--stock-line", "3"], "--furnace"),
    (["trajectory", "--angles", "30"], "--furnace"),
    (["bench", "accuracy", "--only", "grid"], "--csv"),
    (["bench", "accuracy", "--only", "grid"], "--plot"),
    (["replay", "trace.csv", "--url", "http://127.0.0.1:1"], "--furnace"),
    (["replay", "trace.csv", "--url", "http://127.0.0.1:1"], "--report"),
    (["replay", "--url", "http://127.0.0.1:1"], "traces"),
])
def test_an_empty_file_name_is_refused_not_taken_for_the_current_folder(args, option, value):
    """``Path("")`` is the current folder: an unset ``"$PLOT"`` was ". is a folder, not a file"."""
    given = [*args, value] if option == "traces" else [*args, option, value]
    result = run(*given)
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert f"Invalid value for '{option}': is empty or blank; give a file's name" in result.output
