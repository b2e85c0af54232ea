"""The shared typer application object."""
import typer

app = typer.Typer(
    name="gear-twin",
    help="Multi-view RGB-D captures of an articulated object in two states -> sim-ready digital twin.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
