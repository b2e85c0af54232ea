"""`gear-twin view ASSET.urdf`: an interactive viewer (viser, in the browser) with one slider per joint
and buttons for the observed states. Needs the ``viz`` extra: ``pip install 'gear-twin[viz]'``."""
from __future__ import annotations

import importlib.util
import os
import time

import typer
from rich.console import Console

from gear_twin.cli.app import QUIET, VERBOSE, app, setup_logging

INSTALL_HINT = "the viewer needs viser: pip install 'gear-twin[viz]'  (or: pip install viser)"


@app.command()
def view(
    asset: str = typer.Argument(..., help="The asset's URDF (or its folder)."),
    port: int = typer.Option(8080, "--port", help="Port of the viewer (open http://HOST:PORT)."),
    host: str = typer.Option("0.0.0.0", "--host", help="Interface to listen on."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
) -> None:
    """Show an asset in the browser with one slider per joint (needs the `viz` extra)."""
    setup_logging(verbose, quiet)
    console = Console(stderr=True)
    path = os.path.join(asset, "asset.urdf") if os.path.isdir(asset) else asset
    if not os.path.isfile(path) or not path.endswith(".urdf"):
        console.print(f"[red]error:[/red] no URDF at {asset!r}", highlight=False)
        raise typer.Exit(2)
    if importlib.util.find_spec("viser") is None:
        console.print(f"error: {INSTALL_HINT}", style="red", markup=False, highlight=False)
        raise typer.Exit(2)
    from gear_twin.viewer import serve  # slow: trimesh, yourdfpy, viser

    serve(path, port, host)
    console.print(f"viewer on http://{host}:{port} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
