"""The shared typer application object."""
import typer

app = typer.Typer(
    name="gear-twin",
    help="Multi-view RGB-D captures of an articulated object in two states -> sim-ready digital twin.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _main(
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Log debug messages."),
) -> None:
    """gear-twin: capture -> reconstruct -> export -> check."""
    import logging

    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
