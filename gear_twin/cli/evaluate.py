"""`gear-twin eval RESULT_DIR OBJ_DIR`: articulation, chamfer and handle metrics against the capture's gt/.

Prints a table and writes RESULT_DIR/metrics.json (see ``gear.metrics.evaluate``)."""
from __future__ import annotations

import json
import os

import typer
from rich.console import Console
from rich.table import Table

from gear.errors import InputError
from gear_twin.cli.app import QUIET, VERBOSE, app, setup_logging


def _fmt(x, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def render_tables(m: dict) -> list:
    """rich Tables of the metrics dict: summary, per joint, per movable part."""
    summary = Table(title=f"gear-twin eval: {m['num_joints_pred']} predicted / {m['num_joints_gt']} GT joints")
    for col in ("metric", "start", "end", "mean"):
        summary.add_column(col, justify="left" if col == "metric" else "right")
    summary.add_row("Axis Ang (deg)", "", "", _fmt(m["axis_ang"]))
    summary.add_row("Axis Pos (x10, revolute)", "", "", _fmt(m["axis_pos"]))
    summary.add_row("Geo Dist (deg | units)", "", "", _fmt(m["geo_dist"]))
    for key, name in (("cd_s", "CD-s"), ("cd_m", "CD-m"), ("cd_w", "CD-w")):
        c = m[key]
        summary.add_row(f"{name} (x1000)", _fmt(c["start"]), _fmt(c["end"]), _fmt(c["mean"]))
    joints = Table(title="joints (GT -> predicted part)")
    for col in ("GT", "type", "part", "status", "Axis Ang", "Axis Pos", "Geo Dist"):
        joints.add_column(col, justify="right" if col.startswith(("Axis", "Geo")) else "left")
    for j in m["joints"]:
        joints.add_row(str(j["gt"]), j["type"], str(j["pred_part"] or "—"), j["status"],
                       _fmt(j["axis_ang"]), _fmt(j["axis_pos"]), _fmt(j["geo_dist"]))
    parts = Table(title="movable-part chamfer (x1000)")
    for col in ("GT part", "pred part", "pairing", "start", "end", "mean"):
        parts.add_column(col, justify="right" if col in ("start", "end", "mean") else "left")
    for c in m["cd_parts"]:
        parts.add_row(str(c["gt_part"]), str(c["pred_part"] or "—"), c["pairing"],
                      _fmt(c["start"]), _fmt(c["end"]), _fmt(c["mean"]))
    tables = [summary, joints, parts]
    if m.get("handles"):
        tables.append(handle_table(m))
    return tables


def handle_table(m: dict):
    """rich Table of the handle errors (scene units; metres for the benchmark objects)."""
    t = Table(title=f"handles: mean error {_fmt(m['handle_error'])}, max {_fmt(m['handle_error_max'])} (to the true "
                    "handle's centre line)")
    for col in ("GT part", "pred part", "true kind", "found as", "error", "to centre"):
        t.add_column(col, justify="right" if col in ("error", "to centre") else "left")
    for h in m["handles"]:
        t.add_row(str(h["gt_part"]), str(h["pred_part"] or "—"), h["kind"] or "—", h["source"] or "—",
                  _fmt(h["error"], 4), _fmt(h["centre_error"], 4))
    return t


@app.command("eval")
def eval_cmd(
    result_dir: str = typer.Argument(..., help="Reconstruction output folder (result.json + parts/)."),
    obj_dir: str = typer.Argument(..., help="Capture folder holding gt/ (trans.json + GT meshes)."),
    samples: int = typer.Option(10_000, help="Surface samples per mesh for chamfer distances."),
    seeds: int = typer.Option(3, help="Number of sampling seeds (0..n-1) averaged over."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
) -> None:
    """Evaluate a reconstruction against ground truth; prints a table, writes RESULT_DIR/metrics.json."""
    console = Console(quiet=setup_logging(verbose, quiet))
    from gear.metrics import evaluate  # slow: trimesh; keeps --help instant

    try:
        m = evaluate(result_dir, obj_dir, n_samples=samples, seeds=tuple(range(seeds)))
    except (InputError, FileNotFoundError, ValueError) as e:
        Console(stderr=True).print(f"[red]error:[/red] {e}")
        raise typer.Exit(2) from e
    for table in render_tables(m):
        console.print(table)
    for f in m["failures"]:
        console.print(f"[yellow]failure:[/yellow] {f}")
    path = os.path.join(result_dir, "metrics.json")
    with open(path, "w") as fh:
        json.dump(m, fh, indent=2)
    console.print(f"wrote {path}")
