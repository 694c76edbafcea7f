"""The paper's 1080 m^3 furnace (the default furnace file), built once for the whole test session.

Test functions take it as the ``config`` and ``furnace`` fixtures (tests/conftest.py); modules whose
helpers or hypothesis strategies need it at import time import :data:`CONFIG` from here.
"""

from importlib import resources
from pathlib import Path

from burden.model import default_furnace

CONFIG = default_furnace()
FURNACE = CONFIG.furnace


def furnace_file(path, *replacements) -> Path:
    """The default furnace file written to ``path`` with each ``(old, new)`` text replaced once."""
    text = resources.files("burden.model.data").joinpath("furnace_1080.toml").read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new, 1)
    Path(path).write_text(text)
    return Path(path)


WIDE_STOCK_LINES = ("stock_line_range_m = [0.0, 6.0]", "stock_line_range_m = [-1.0, 10.0]")
"""A furnace whose operating range reaches above the chute tips, where the physics refuses a charge."""
