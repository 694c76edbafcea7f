"""``burden``: the command-line entry point."""

from . import model_commands  # noqa: F401  (registers trajectory, correct)
from .app import app


def main():
    app()
