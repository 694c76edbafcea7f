"""The hypothesis profiles of tests/conftest.py: CI replays fixed examples, ``thorough`` draws fresh ones."""

from hypothesis import settings


def test_the_default_profile_is_derandomized_and_the_thorough_one_is_not():
    assert settings.get_profile("default").derandomize is True
    assert settings.get_profile("thorough").derandomize is False
    assert settings.get_profile("thorough").max_examples == 2000
