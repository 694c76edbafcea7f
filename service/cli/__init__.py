"""``burden``: the command-line entry point."""

from . import bench  # noqa: F401  (registers bench accuracy, bench speed)
from . import charge  # noqa: F401  (registers charge)
from . import model_commands  # noqa: F401  (registers trajectory, correct)
from . import serve  # noqa: F401  (registers serve)
from . import replay  # noqa: F401  (registers replay)
from .app import app


def main():
    app()
