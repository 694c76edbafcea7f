"""``burden``: the command-line entry point."""

import sys

from burden.model.errors import BurdenError

from . import (
    bench,  # noqa: F401  (registers bench accuracy, bench speed)
    charge,  # noqa: F401  (registers charge)
    model_commands,  # noqa: F401  (registers trajectory, correct)
    replay,  # noqa: F401  (registers replay)
    serve,  # noqa: F401  (registers serve)
)
from .app import app
from .options import StandardOutput


def main():
    sys.stdout = StandardOutput(sys.stdout)
    try:
        app()
    except BurdenError as exc:  # raised by StandardOutput outside a command's own handling
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
