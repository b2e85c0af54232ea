"""`gear-twin build OBJ_DIR -o OUT/asset.urdf`: capture -> reconstruct -> export -> check -> report
(the build itself is ``gear_twin.build``; this module is its command line)."""
from __future__ import annotations

import os
from typing import List, Optional

import typer
from rich.console import Console
from rich.markup import escape

from gear.errors import InputError
from gear_twin.cli.app import QUIET, VERBOSE, app, setup_logging


@app.command()
def build(
    obj_dir: str = typer.Argument(..., help="Capture folder (ArtGS/GEAR or PARIS format), two states."),
    out: str = typer.Option(..., "-o", "--out", help="URDF to write, e.g. OUT/asset.urdf; OUT/ gets everything."),
    preset: str = typer.Option("fast", "--preset", help="fast | paper | a TOML file (e.g. a previous OUT/settings.toml)."),
    num_parts: Optional[int] = typer.Option(None, "--num-parts", help="Number of movable parts K (estimated if omitted)."),
    device: str = typer.Option("cpu", "--device", help="cpu | cuda."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed for every stage (same input + preset + seed = same asset)."),
    set_: List[str] = typer.Option([], "--set", help="Override one setting: section.field=value or "
                                   "section.sub.field=value (repeatable); sections build, recon, init, em, mesh, "
                                   "export, check."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing non-empty output folder."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
) -> None:
    """Build a validated sim-ready twin: reconstruct -> export -> check, with report.html."""
    quiet = setup_logging(verbose, quiet)
    from gear_twin.build import resolve_settings, run_build  # slow: torch, simulators; keeps --help instant

    console = Console(stderr=True, soft_wrap=True, quiet=quiet)  # long paths stay on one line (copy-pasteable)
    try:
        eff = resolve_settings(preset, set_, seed, num_parts, device)
        outcome = run_build(obj_dir, out, eff, overwrite, console)
    except InputError as e:
        Console(stderr=True, soft_wrap=True).print(f"[red]error:[/red] {escape(str(e))}", highlight=False)
        raise typer.Exit(2) from e
    except KeyboardInterrupt:
        console.print("[red]interrupted[/red]: nothing was written (the partial output was removed)")
        raise typer.Exit(130)
    _summary(console, outcome)
    if not outcome.passed:
        raise typer.Exit(1)


def _summary(console: Console, o) -> None:
    if o.retry_note:
        console.print(f"retried: {escape(o.retry_note)}", highlight=False)
    for d in o.degraded:
        console.print(f"[yellow]degraded:[/yellow] {escape(d)}", highlight=False)
    console.print("timings: " + ", ".join(f"{k} {v:.1f}s" for k, v in o.timings.items()))
    final = Console(stderr=True, soft_wrap=True)  # the result line shows even with -q
    if o.passed:
        final.print(f"[green]PASS[/green]: wrote {escape(o.urdf)}")
    else:
        final.print(f"[red]FAILED[/red]: the asset {escape(o.urdf)} was written but failed {len(o.failures)} check(s):")
        for f in o.failures[:10]:
            console.print(f"  - {escape(f)}", highlight=False)
    console.print(f"report: {escape(os.path.join(o.out_dir, 'report.html'))}")
