"""``burden``: the command-line entry point."""

from . import (
    bench,  # noqa: F401  (registers bench accuracy, bench speed)
    charge,  # noqa: F401  (registers charge)
    model_commands,  # noqa: F401  (registers trajectory, correct)
    replay,  # noqa: F401  (registers replay)
    serve,  # noqa: F401  (registers serve)
)
from .app import app


def main():
    app()
