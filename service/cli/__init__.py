"""``burden``: the command-line entry point."""

import os
import signal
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
    sys.stdout = output = StandardOutput(sys.stdout)
    try:
        app()
    except BurdenError as exc:  # raised by StandardOutput outside a command's own handling
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    except SystemExit:
        if output.reader_gone:
            end_as_a_broken_pipe_does()
        raise


def end_as_a_broken_pipe_does():
    """End the process by SIGPIPE, as ``cat`` or ``grep`` end when their reader went away: no message, and
    status 141 in a shell (``set -o pipefail``), not 1, which ``burden replay`` gives to rows that were
    not as expected. The command has ended first, its files written or removed."""
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGPIPE)
