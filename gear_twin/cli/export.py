"""`gear-twin export RESULT_DIR -o out/asset.urdf`: a reconstruction result -> sim-ready asset folder
(URDF named by -o, MJCF with the same stem beside it, scene.xml, assets/, README.md). The folder is
written to a temp folder and moved into place at the end."""
from __future__ import annotations

import dataclasses
import os
from typing import List, Optional

import typer
from rich.console import Console

from gear.errors import InputError
from gear_twin.cli.app import QUIET, VERBOSE, app, setup_logging
from gear_twin.config import section_settings
from gear_twin.staging import staged_dir
from twin.settings import ExportSettings


def export_settings(preset: Optional[str], sets: List[str], recenter: bool) -> ExportSettings:
    """ExportSettings from the preset's [export] table, ``--set export.field=value`` and --recenter."""
    settings = section_settings(ExportSettings, "export", preset, sets, "export")
    return dataclasses.replace(settings, recenter=True) if recenter else settings


@app.command("export")
def export_cmd(
    result_dir: str = typer.Argument(..., help="Reconstruction folder (result.json + parts/*.ply)."),
    out: str = typer.Option(..., "-o", "--out", help="URDF path to write, e.g. out/asset.urdf (MJCF beside it)."),
    recenter: bool = typer.Option(False, "--recenter", help="Put the base on the floor at the origin (recorded in README)."),
    preset: Optional[str] = typer.Option(None, "--preset", help="Preset name (fast | paper) or TOML file; its export table applies."),
    set_: List[str] = typer.Option([], "--set", help="Override one setting, e.g. --set export.collision=convex_hull"),
    name: Optional[str] = typer.Option(None, "--name", help="Asset name (default: the capture folder's name)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing non-empty output folder."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
) -> None:
    """Export a reconstruction as URDF + MJCF with collision hulls, inertia and limits."""
    console = Console(stderr=True, quiet=setup_logging(verbose, quiet))
    from twin.export import export  # slow: trimesh, CoACD
    from twin.from_result import load_articulated  # slow: as above
    try:
        if not out.endswith(".urdf"):
            raise InputError(f"-o must name the URDF file (…/asset.urdf), got {out!r}")
        if not os.path.isfile(os.path.join(result_dir, "result.json")):
            raise InputError(f"{result_dir!r} holds no result.json: run `gear-twin reconstruct` first")
        try:
            settings = export_settings(preset, set_, recenter)
        except (ValueError, FileNotFoundError) as e:
            raise InputError(str(e)) from e
        try:
            obj = load_articulated(result_dir, name)
        except ValueError as e:
            raise InputError(str(e)) from e
        out_dir = os.path.dirname(os.path.abspath(out))
        with staged_dir(out_dir, overwrite) as tmp:
            paths = export(obj, tmp, settings, urdf_name=os.path.basename(out))
    except InputError as e:
        Console(stderr=True).print(f"[red]error:[/red] {e}")
        raise typer.Exit(2) from e
    rep = paths.report
    console.print(f"wrote {out} and {os.path.splitext(out)[0]}.xml ({len(obj.parts)} parts, {len(obj.joints)} joints)")
    for jn, j in rep.joints.items():
        console.print(f"  {jn}: {j.type} axis {tuple(round(a, 3) for a in j.axis)} limits "
                      f"[{j.limits[0]:.3f}, {j.limits[1]:.3f}]")
    for d in rep.degraded:
        console.print(f"[yellow]degraded:[/yellow] {d}", markup=True)
