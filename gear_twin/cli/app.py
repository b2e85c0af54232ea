"""The shared typer application, and the ``-v`` / ``-q`` flags every command takes.

``gear-twin -v build ...`` and ``gear-twin build -v ...`` mean the same: the callback sets the logging
up from the flags before the command, and each command sets it up again from its own flags
(``gear_twin.logs.configure``), so either place works.
"""
from __future__ import annotations

import typer

from gear_twin import logs

app = typer.Typer(
    name="gear-twin",
    help="Multi-view RGB-D captures of an articulated object in two states -> sim-ready digital twin.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

VERBOSE = typer.Option(False, "--verbose", "-v", help="Also show every log message (debug included).")
QUIET = typer.Option(False, "--quiet", "-q", help="Show errors only (and the final result line).")
_FLAGS = {"verbose": False, "quiet": False}


@app.callback()
def _main(verbose: bool = VERBOSE, quiet: bool = QUIET) -> None:
    """gear-twin: capture -> reconstruct -> export -> check."""
    _FLAGS.update(verbose=verbose, quiet=quiet)
    logs.configure(verbose, quiet)


def setup_logging(verbose: bool, quiet: bool) -> bool:
    """Logging for one command from its own flags and the app's; returns whether output is quiet."""
    verbose, quiet = verbose or _FLAGS["verbose"], quiet or _FLAGS["quiet"]
    logs.configure(verbose, quiet and not verbose)
    return quiet and not verbose
