"""Shared test settings and fixtures: hypothesis profiles (``HYPOTHESIS_PROFILE=thorough`` for a long
run) and the paper's furnace."""

import os

import pytest
from hypothesis import HealthCheck, settings

from tests import paper

settings.register_profile("default", max_examples=60, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=2000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture(scope="session")
def config():
    """The paper's furnace (the default furnace file)."""
    return paper.CONFIG


@pytest.fixture(scope="session")
def furnace(config):
    """The paper's furnace geometry, chute and feeder."""
    return config.furnace
