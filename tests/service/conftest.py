"""Fixtures of the REST service tests: an app on a fresh SQLite file, and an in-process client."""

from __future__ import annotations

import warnings

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # Starlette's notice that its TestClient will move to httpx2
    from fastapi.testclient import TestClient

from burden.service.app import create_app
from burden.service.config import Settings

BASE_URL = "http://localhost"
"""As a browser on the server names it: the service listens on 127.0.0.1 and answers to its loopback names only
(Starlette's client says ``testserver`` otherwise)."""


def make_client(settings: Settings) -> TestClient:
    return TestClient(create_app(settings), base_url=BASE_URL, raise_server_exceptions=False)


@pytest.fixture
def api_settings(tmp_path) -> Settings:
    return Settings(db=str(tmp_path / "burden.db"))


@pytest.fixture
def client(api_settings):
    with make_client(api_settings) as c:
        yield c


@pytest.fixture(scope="module")
def shared_client(tmp_path_factory):
    """One app for a whole module, for tests that log nothing."""
    with make_client(Settings(db=str(tmp_path_factory.mktemp("shared") / "burden.db"))) as c:
        yield c
