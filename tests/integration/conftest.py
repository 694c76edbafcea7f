"""One deployment for the integration tests, and every trace replayed into it once.

With ``BURDEN_URL`` set the tests run against that deployment (the compose rig does this);
without it they start ``burden serve`` as a subprocess on a free port with a fresh SQLite file.
``BURDEN_API_KEY``, when set, is sent as ``X-API-Key`` (and configured on the subprocess).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from burden.service.bench.server import running_server
from burden.service.cli.replay import summary
from burden.service.replay import Replayer, Report, read_trace, service_matrices
from tests.log_pages import whole_log

REPORT = pytest.StashKey[Report]()
TRACES = Path(__file__).resolve().parents[2] / "deploy" / "traces"


@dataclass(frozen=True)
class Replayed:
    """A replay of every trace, with the dump log before and after it (oldest first)."""

    report: Report
    log_before: list[dict]
    log_after: list[dict]
    furnace: dict


@pytest.fixture(scope="session")
def trace_files() -> list[Path]:
    """Every trace in deploy/traces, in name order."""
    return sorted(TRACES.glob("*.csv"))


@pytest.fixture(scope="session")
def api_key() -> str | None:
    return os.environ.get("BURDEN_API_KEY") or None


@pytest.fixture(scope="session")
def service_url(tmp_path_factory, api_key):
    """The deployment under test: ``BURDEN_URL``, or a fresh ``burden serve`` subprocess."""
    url = os.environ.get("BURDEN_URL")
    if url:
        yield url.rstrip("/")
        return
    settings = {"api_key": api_key} if api_key else {}
    with running_server(tmp_path_factory.mktemp("deployment"), **settings) as server:
        yield server.url


@pytest.fixture(scope="session")
def client(service_url):
    with httpx.Client(base_url=service_url, timeout=60.0) as client:
        yield client


@pytest.fixture(scope="session")
def replayed(client, api_key, trace_files, pytestconfig) -> Replayed:
    """Every trace replayed into the one deployment."""
    before = whole_log(client)
    report = Replayer(client, service_matrices(client), api_key=api_key).play([read_trace(p) for p in trace_files])
    pytestconfig.stash[REPORT] = report
    furnace = client.get("/v1/furnace").json()
    return Replayed(report, before, whole_log(client), furnace)


def pytest_terminal_summary(terminalreporter, config):
    """The replay's summary, as ``burden replay`` prints it: against a deployment, or with ``-v``."""
    report = config.stash.get(REPORT, None)
    if report is not None and (os.environ.get("BURDEN_URL") or config.getoption("verbose") > 0):
        terminalreporter.section("replay of deploy/traces")
        terminalreporter.write_line(summary(report))
