"""`gear-twin check ASSET.urdf --observed OBJ_DIR`: validate a built asset in MuJoCo and PyBullet against the
capture (see ``sim_checks.validate``). Prints a pass/fail table, writes report.json, check.html and the
side-by-side images into the output folder; exit code 0 = every check passed, 1 = a threshold failed,
2 = unusable input (missing asset, unknown preset, bad --set)."""
from __future__ import annotations

import os

import typer
from rich.console import Console

from gear_twin.cli.app import QUIET, VERBOSE, app, setup_logging
from gear_twin.config import section_settings


def write_html(report, out_dir: str) -> str:
    """A standalone check.html around ``sim_checks.html_section``."""
    from sim_checks import html_section  # slow: simulators

    path = os.path.join(out_dir, "check.html")
    with open(path, "w") as f:
        f.write('<!doctype html><html><head><meta charset="utf-8"><title>gear-twin check</title></head><body>'
                + html_section(report, out_dir) + "</body></html>")
    return path


@app.command("check")
def check_cmd(
    asset: str = typer.Argument(..., help="The asset's URDF (the MJCF beside it is checked too), or its folder."),
    observed: str = typer.Option(None, "--observed", help="Capture folder (ArtGS/GEAR or PARIS) to compare with."),
    result: str = typer.Option(None, "--result", help="Reconstruction folder (result.json): the reference motion."),
    out: str = typer.Option(None, "-o", "--out", help="Output folder for report.json and images (default: ASSET_DIR/check)."),
    preset: str = typer.Option(None, "--preset", help="Preset name or TOML file whose [check] table sets thresholds."),
    set_: list[str] = typer.Option(None, "--set", help="Override one setting, e.g. --set check.observed.iou_min=0.9"),
    failures_only: bool = typer.Option(False, "--failures-only", help="Print only the failing rows."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
) -> None:
    """Validate a built asset in both simulators against the observed states; non-zero exit on failure."""
    console = Console(quiet=setup_logging(verbose, quiet))
    from sim_checks import CheckSettings, resolve_asset, rich_table, validate  # slow: MuJoCo, PyBullet

    try:
        settings = section_settings(CheckSettings, "check", preset, set_, "check")
        files = resolve_asset(asset)
        missing = [p for p in (files.urdf, files.mjcf) if not os.path.isfile(p)]
        if missing and not (os.path.isfile(files.urdf) or os.path.isfile(files.mjcf)):
            raise FileNotFoundError(f"no asset at {asset!r} (looked for {missing})")
        if observed is not None and not os.path.isdir(observed):
            raise FileNotFoundError(f"--observed {observed!r} is not a folder")
        if result is not None and not os.path.isfile(os.path.join(result, "result.json")):
            raise FileNotFoundError(f"--result {result!r} holds no result.json")
    except (ValueError, FileNotFoundError) as e:
        Console(stderr=True).print(f"[red]error:[/red] {e}")
        raise typer.Exit(2) from e
    out_dir = out or os.path.join(files.folder, "check")
    if observed is None:
        console.print("[yellow]warning:[/yellow] no --observed capture: the observation checks fail as not run")
    report = validate(files, observed, settings, result=result, out_dir=out_dir)
    console.print(rich_table(report, failures_only=failures_only))
    for m in report.messages:
        console.print(f"note: {m}", style="yellow", markup=False)
    html = write_html(report, out_dir)
    console.print(f"reference motion: {report.reference}")
    console.print(f"wrote {os.path.join(out_dir, 'report.json')}, {html} and {len(report.images)} images")
    Console().print("[green]PASS[/green]" if report.passed else f"[red]FAIL[/red]: {len(report.failures)} of "
                    f"{len(report.checks)} checks failed")
    if not report.passed:
        raise typer.Exit(1)
