"""`gear-twin reconstruct OBJ_DIR -o RESULT_DIR`: parts, joints and part meshes of a two-state capture.

Writes RESULT_DIR/result.json (gear.io.result.ArticulationResult), parts/{state}/*.ply, renders/ (part
segmentation), surfels.npz and reconstruct.log (every log message). Everything is written to a temp
folder and moved into place at the end.
"""
from __future__ import annotations

import os
import sys
from typing import List, Optional

import typer
from rich.console import Console
from rich.table import Table

from gear.errors import InputError
from gear_twin import logs
from gear_twin.cli.app import QUIET, VERBOSE, app, setup_logging
from gear_twin.config import parse_set
from gear_twin.staging import staged_dir


@app.command()
def reconstruct(
    obj_dir: str = typer.Argument(..., help="Capture folder (ArtGS/GEAR or PARIS format)."),
    out: str = typer.Option(..., "-o", "--out", help="Result folder to write."),
    preset: str = typer.Option("fast", "--preset", help="Preset name in configs/ (fast | paper) or a TOML path."),
    num_parts: Optional[int] = typer.Option(None, "--num-parts", help="Number of movable parts K (estimated if omitted)."),
    schedule: Optional[str] = typer.Option(None, "--schedule", help="em | joint | staged (the seed's ablations)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed for every stage."),
    set_: List[str] = typer.Option([], "--set", help="Override one setting, e.g. --set em.iterations=200 (repeatable)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing non-empty result folder."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
):
    """Reconstruct parts, joints and part meshes (GEAR: surfels -> coarse init -> EM)."""
    console = Console(stderr=True, quiet=setup_logging(verbose, quiet))
    from gear.io import load_scene  # slow: torch (and the stages below)
    from gear.io.result import save_result  # slow: as above
    from gear.reconstruct import reconstruct as run  # slow: as above
    from gear_twin.build import pipeline_settings  # slow: imports every stage's settings

    try:
        overrides = parse_set(set_)
        if schedule is not None:
            if schedule not in ("em", "joint", "staged"):
                raise InputError(f"--schedule must be em, joint or staged, got {schedule!r}")
            overrides.setdefault("em", {})["schedule"] = schedule
        if num_parts is not None and num_parts < 1:
            raise InputError(f"--num-parts must be >= 1, got {num_parts}")
        try:
            settings = pipeline_settings(preset, overrides, seed)
        except (ValueError, FileNotFoundError) as e:
            raise InputError(str(e)) from e
        with staged_dir(out, overwrite) as tmp, logs.log_file(os.path.join(tmp, "reconstruct.log")):
            scene = load_scene(obj_dir)
            result, meshes = run(scene, settings, num_parts=num_parts, out_dir=tmp,
                                 progress=lambda m: console.print(f"[dim]{m}[/dim]"))
            save_result(result, tmp, meshes)
    except InputError as e:
        Console(stderr=True).print(f"[red]error:[/red] {e}")
        raise typer.Exit(code=2)
    _print_summary(console, result, out)
    sys.stdout.flush()


def _print_summary(console: Console, result, out: str) -> None:
    t = Table(title=f"{len(result.joints)} movable part(s), canonical state {result.canonical_state!r}")
    for col in ("part", "type", "axis", "origin", "amount"):
        t.add_column(col)
    for j in result.joints:
        other = [v for k, v in j.state_values.items() if k != result.canonical_state]
        amt = other[0] if other else 0.0
        t.add_row(str(j.part), j.type, "(" + ", ".join(f"{a:+.4f}" for a in j.axis) + ")",
                  "(" + ", ".join(f"{a:+.4f}" for a in j.origin) + ")",
                  f"{amt * 57.29577951308232:.3f} deg" if j.type == "revolute" else f"{amt:.5f}")
    Console(quiet=console.quiet).print(t)
    timing = ", ".join(f"{k} {v:.1f}s" for k, v in result.timings.items())
    console.print(f"regions: {result.region_source}; timings: {timing}")
    for d in result.degraded:
        console.print(f"[yellow]degraded:[/yellow] {d}")
    Console(stderr=True).print(f"wrote {out}/result.json")
