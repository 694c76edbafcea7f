"""The paper's 1080 m^3 furnace (the default furnace file), built once for the whole test session.

Test functions take it as the ``config`` and ``furnace`` fixtures (tests/conftest.py); modules whose
helpers or hypothesis strategies need it at import time import :data:`CONFIG` from here.
"""

from burden.model import default_furnace

CONFIG = default_furnace()
FURNACE = CONFIG.furnace
