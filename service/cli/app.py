"""The ``burden`` command-line application; each command module registers itself on ``app``."""

import typer

app = typer.Typer(
    name="burden",
    help="Burden distribution of a bell-less top, and chute-angle correction for the stock line.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts are plain: units in brackets ([m], [deg]) are not markup
)
