"""``burden``, the console script. ``pip install burden`` brings the model alone, and the command
line lives in the ``service`` extra: without it, the script says which install brings it instead
of ending in a traceback."""

import sys


def main():
    try:
        from .cli import main as command_line
    except ModuleNotFoundError as exc:
        if (exc.name or "burden").partition(".")[0] == "burden":
            raise  # a module of the project's own is missing: a broken install, not a missing extra
        print(f"error: the burden command line needs the service extra, which brings {exc.name}: "
              'pip install "burden[service]"', file=sys.stderr)
        sys.exit(2)
    command_line()
