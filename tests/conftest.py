"""Shared test settings and fixtures: hypothesis profiles and the paper's furnace.

The default profile is derandomized, so that every run of the suite (and CI) tries the same
examples and a failure can be replayed; ``HYPOTHESIS_PROFILE=thorough`` draws fresh random ones
(2,000 a test that does not set its own count), to look for new failures."""

import os

import pytest
from hypothesis import HealthCheck, settings

from tests import paper

settings.register_profile("default", max_examples=60, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
# derandomize is set here because registering over the active profile ("default") loads it, so
# without it this profile would inherit the default's derandomize=True and draw the same examples.
settings.register_profile("thorough", max_examples=2000, deadline=None, derandomize=False,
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
