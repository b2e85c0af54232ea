"""`gear-twin synth NAME -o DIR`: render a procedural articulated object into a two-state capture
(ArtGS / GEAR format + gt/), and `gear-twin synth --list`: the objects and their joints.
The options' defaults are ``benchgen.settings.SynthSettings``'s."""
from __future__ import annotations

import dataclasses
import math
import os
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from benchgen.settings import NoiseSettings, SynthSettings, noise_preset
from gear_twin.cli.app import QUIET, VERBOSE, app, setup_logging
from gear_twin.config import apply_overrides, parse_set

_D = SynthSettings()


def joint_summary(obj) -> str:
    """Compact joint summary, e.g. '4 prismatic (0.12 0.16 0.08 0.19) + 2 revolute (89° 60°)' (start → end motion)."""
    groups = []
    for kind in ("prismatic", "revolute"):
        js = [j for j in obj.joints if j.type == kind]
        if js:
            d = [j.state_values["end"] - j.state_values["start"] for j in js]
            vals = " ".join(f"{math.degrees(v):.0f}°" if kind == "revolute" else f"{v:.2f}" for v in d)
            groups.append(f"{len(js)} {kind} ({vals})")
    return " + ".join(groups)


def list_table(seed: int = 0, scale: float = 1.0) -> Table:
    """A rich Table with one row per procedural object (built at ``seed``/``scale``)."""
    from benchgen import procedural  # slow: trimesh; only --list builds objects here

    t = Table(title=f"procedural objects (seed {seed}, scale {scale:g})")
    for col in ("name", "parts", "joints: motion start → end", "size", "description"):
        t.add_column(col)
    for name in procedural.NAMES:
        obj = procedural.make(name, seed=seed, scale=scale)
        ext = obj.bounds()[1] - obj.bounds()[0]
        t.add_row(name, str(len(obj.parts)), joint_summary(obj), "×".join(f"{x:.2f}" for x in ext),
                  procedural.describe(name))
    return t


@app.command("synth")
def synth(
    name: Optional[str] = typer.Argument(None, help="Procedural object name (see --list)."),
    out: Optional[str] = typer.Option(None, "-o", "--out", help="Output capture folder."),
    views: int = typer.Option(_D.views, help="Train views per state."),
    test_views: int = typer.Option(_D.test_views, help="Test views per state."),
    res: int = typer.Option(_D.res, help="Image resolution (square)."),
    seed: int = typer.Option(_D.seed, help="Seed for the object, cameras, regions and noise."),
    regions: bool = typer.Option(_D.regions, "--regions", help="Also write per-view region maps (mask/NNNN.npy)."),
    noise: str = typer.Option(_D.noise, help="Capture noise preset: none | realistic."),
    scale: float = typer.Option(_D.scale, help="Object scale (largest dimension ~ SCALE scene units)."),
    material: str = typer.Option(_D.material, help="Object material: textured | plain | dark."),
    overwrite: bool = typer.Option(_D.overwrite, "--overwrite", help="Replace an existing scene in OUT."),
    list_objects: bool = typer.Option(False, "--list", help="List the procedural objects and exit."),
    sets: Optional[list[str]] = typer.Option(None, "--set", help="Finer settings, repeatable: synth.FIELD=V "
                                             "(SynthSettings), noise.FIELD=V (NoiseSettings, on top of --noise), "
                                             "object.PARAM=V (procedural parameter, e.g. object.open_deg=45)."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
) -> None:
    """Render a procedural object at both states in MuJoCo and write the ArtGS/GEAR dataset + ground truth."""
    console = Console(quiet=setup_logging(verbose, quiet))
    if list_objects:
        console = Console(width=max(console.width, 150))
        console.print(list_table(seed=seed, scale=scale))
        return
    if not name or not out:
        console.print("[red]error:[/red] give an object NAME and -o DIR (or --list)")
        raise typer.Exit(2)
    os.environ.setdefault("MUJOCO_GL", "egl")
    from benchgen import procedural  # slow: trimesh + MuJoCo rendering
    from benchgen.synth import synthesize  # slow: as above

    try:
        settings, params = _settings(sets or [], dict(views=views, test_views=test_views, res=res, seed=seed,
                                     regions=regions, noise=noise, scale=scale, material=material, overwrite=overwrite))
        obj = procedural.make(name, seed=settings.seed, scale=settings.scale, material=settings.material, **params)
        result = synthesize(obj, out, settings)
    except (KeyError, ValueError, FileExistsError) as e:
        Console(stderr=True).print(f"[red]error:[/red] {e.args[0] if isinstance(e, KeyError) else e}")
        raise typer.Exit(2) from e
    t = result.timings
    console.print(f"wrote {out}: {len(result.info['parts'])} parts, {views}+{test_views} views/state at {res}px, "
                  f"noise {noise}{', regions' if regions else ''}  ({t['total']:.1f} s: export {t['export']:.1f}, "
                  f"render {t['render']:.1f}, write {t['write']:.1f})")
    console.print(joint_summary_from_info(result.info))


def _settings(sets: list[str], flags: dict) -> tuple[SynthSettings, dict]:
    """(SynthSettings, procedural parameters) from the flags and ``--set`` overrides (unknown sections or
    fields raise ValueError)."""
    table = parse_set(sets)
    unknown = sorted(set(table) - {"synth", "noise", "object"})
    if unknown:
        raise ValueError(f"--set sections {unknown} unknown; use synth.*, noise.* or object.*")
    settings = apply_overrides(SynthSettings(**flags), table.get("synth"))
    noise = apply_overrides(noise_preset(settings.noise) if isinstance(settings.noise, str) else settings.noise,
                            table.get("noise"))
    settings = dataclasses.replace(settings, noise=noise if isinstance(noise, NoiseSettings) else settings.noise)
    params = {}
    for k, v in (table.get("object") or {}).items():
        try:
            params[k] = float(v)
        except ValueError as e:
            raise ValueError(f"object.{k}: not a number ({v!r})") from e
    return settings, params


def joint_summary_from_info(info: dict) -> str:
    out = []
    for j in info["joints"]:
        a, b = j["state_values"]["start"], j["state_values"]["end"]
        if j["type"] == "revolute":
            out.append(f"  {j['name']}: revolute {math.degrees(a):.1f}° → {math.degrees(b):.1f}°")
        else:
            out.append(f"  {j['name']}: prismatic {a:.3f} → {b:.3f}")
    return "\n".join(out)
