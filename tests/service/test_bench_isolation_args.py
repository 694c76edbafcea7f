"""``burden bench isolation`` refuses, before any work, clients too few to fill the what-if
executor (the loaded samples wait for it to be full): ``error: --whatifs: ...``, exit status 2."""

from __future__ import annotations

import contextlib
import subprocess

import pytest

from burden.model.errors import BurdenError
from burden.service.bench import isolation
from burden.service.bench.server import ServerNotReady, burden_command, environment
from burden.service.config import Settings
from tests.service.conftest import make_client

DEADLINE_S = 60


def bench(*options: str) -> subprocess.CompletedProcess:
    return subprocess.run(burden_command() + ["bench", "isolation", *options], env=environment({}),
                          capture_output=True, text=True, timeout=DEADLINE_S, check=False)


@pytest.mark.parametrize("whatifs", ["1", "10"])
def test_too_few_clients_are_refused_naming_the_option_and_the_least(whatifs):
    done = bench("--whatifs", whatifs, "--samples", "1")
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr + done.stdout, done.stderr
    assert done.stderr.startswith(f"error: --whatifs: {whatifs} clients cannot fill"), done.stderr
    assert "2 running and 8 waiting" in done.stderr and "give at least 11" in done.stderr, done.stderr


def test_the_least_is_the_executor_capacity_plus_one():
    workers, queue = isolation.executor_capacity()
    defaults = Settings.model_fields
    assert (workers, queue) == (defaults["whatif_workers"].default, defaults["whatif_queue"].default)
    isolation.check_clients(workers + queue + 1, workers, queue)
    with pytest.raises(BurdenError, match=rf"^--whatifs: .*give at least {workers + queue + 1}$"):
        isolation.check_clients(workers + queue, workers, queue)
    isolation.check_clients(2, 1, 0)


def test_no_server_is_started_for_too_few_clients(monkeypatch):
    def no_server(*args, **kwargs):
        raise AssertionError("a server was started for a refused --whatifs")

    monkeypatch.setattr(isolation, "running_server", no_server)
    with pytest.raises(BurdenError, match=r"^--whatifs: 1 clients cannot fill"):
        isolation.run(whatifs=1, samples=1)


def test_the_bench_server_has_the_capacity_it_was_checked_against_and_a_failed_start_is_an_error(
        monkeypatch, tmp_path):
    started = {}

    @contextlib.contextmanager
    def failing_server(folder, **settings):
        started.update(settings)
        log = tmp_path / "serve.log"
        log.write_text("error: something the server said\n")
        raise ServerNotReady(["burden"], log)
        yield

    monkeypatch.setattr(isolation, "running_server", failing_server)
    with pytest.raises(ServerNotReady, match=r"^burden serve: did not become ready; its log:\nerror: something the "
                                             r"server said\n$"):
        isolation.run(whatifs=11, samples=1)
    assert started == {"whatif_workers": 2, "whatif_queue": 8}


def test_the_costly_whatif_is_answered_by_the_default_furnace(tmp_path):
    """Not a 422: a what-if the model refuses is cheap, and the loaded samples would measure nothing."""
    with make_client(Settings(db=str(tmp_path / "burden.db"))) as client:
        answer = client.post("/v1/corrections", json=isolation.COSTLY_WHATIF)
    assert answer.status_code == 200, answer.text
