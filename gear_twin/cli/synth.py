"""`gear-twin synth NAME -o DIR`: render a procedural articulated object into a two-state capture
(ArtGS / GEAR format + gt/); `gear-twin synth --random SEED [--family F] -o DIR`: the same for a
randomized object (``benchgen.families``); `gear-twin synth --list`: the objects, their joints and the
families. The options' defaults are ``benchgen.settings.SynthSettings``'s."""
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


def family_table(seed: int = 0) -> Table:
    """A rich Table with one row per random object family (an example built at ``seed``)."""
    from benchgen import families  # slow: trimesh; only --list builds objects here

    t = Table(title=f"random families (--random SEED --family NAME; example: seed {seed})")
    for col in ("family", "parts", "joints: motion start → end", "size (m)", "description"):
        t.add_column(col)
    for name in families.NAMES:
        obj = families.make_random(seed, name)
        ext = obj.bounds()[1] - obj.bounds()[0]
        t.add_row(name, str(len(obj.parts)), joint_summary(obj), "×".join(f"{x:.2f}" for x in ext),
                  families.describe(name))
    return t


@app.command("synth")
def synth(
    name: Optional[str] = typer.Argument(None, help="Procedural object name (see --list)."),
    out: Optional[str] = typer.Option(None, "-o", "--out", help="Output capture folder."),
    random_seed: Optional[int] = typer.Option(None, "--random", metavar="SEED",
                                         help="A randomized object from this seed instead of NAME (see --list)."),
    family: Optional[str] = typer.Option(None, help="With --random: the object family (default: drawn from SEED)."),
    views: int = typer.Option(_D.views, help="Train views per state."),
    test_views: int = typer.Option(_D.test_views, help="Test views per state."),
    res: int = typer.Option(_D.res, help="Image resolution (square)."),
    seed: Optional[int] = typer.Option(None, help=f"Seed for the object, cameras, regions and noise (default {_D.seed}; "
                                       "with --random: SEED)."),
    regions: bool = typer.Option(_D.regions, "--regions", help="Also write per-view region maps (mask/NNNN.npy)."),
    noise: str = typer.Option(_D.noise, help="Capture noise preset: none | realistic."),
    scale: float = typer.Option(_D.scale, help="Object scale (largest dimension ~ SCALE scene units)."),
    material: Optional[str] = typer.Option(None, help=f"Object material: textured | plain | dark (default {_D.material}) "
                                           "or a surface (wood_light, wood_dark, paint, metal, black, glossy; "
                                           "with --random: the body's, default drawn)."),
    overwrite: bool = typer.Option(_D.overwrite, "--overwrite", help="Replace an existing scene in OUT."),
    list_objects: bool = typer.Option(False, "--list", help="List the procedural objects and the families, and exit."),
    sets: Optional[list[str]] = typer.Option(None, "--set", help="Finer settings, repeatable: synth.FIELD=V "
                                             "(SynthSettings), noise.FIELD=V (NoiseSettings, on top of --noise), "
                                             "object.PARAM=V (procedural parameter, e.g. object.open_deg=45; with "
                                             "--random a family option, e.g. object.drawers=3)."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
) -> None:
    """Render a procedural or randomized object at both states in MuJoCo and write the ArtGS/GEAR dataset +
    ground truth."""
    console = Console(quiet=setup_logging(verbose, quiet))
    if list_objects:
        console = Console(width=max(console.width, 150))
        console.print(list_table(seed=_D.seed if seed is None else seed, scale=scale))
        console.print(family_table(seed=_D.seed if seed is None else seed))
        return
    rnd = random_seed is not None
    problem = ("give an object NAME or --random SEED, not both" if name and rnd else
               "--family needs --random SEED" if family and not rnd else
               "give an object NAME (or --random SEED) and -o DIR (or --list)" if not (name or rnd) or not out else None)
    if problem:
        Console(stderr=True).print(f"[red]error:[/red] {problem}")
        raise typer.Exit(2)
    os.environ.setdefault("MUJOCO_GL", "egl")
    from benchgen.synth import synthesize  # slow: trimesh + MuJoCo rendering

    try:
        seed = (random_seed if rnd else _D.seed) if seed is None else seed
        flags = dict(views=views, test_views=test_views, res=res, seed=seed, regions=regions, noise=noise,
                     scale=scale, material=material or _D.material, overwrite=overwrite)
        settings, params = _settings(sets or [], flags)
        result = synthesize(_object(name, random_seed, family, material, settings, params), out, settings)
    except (KeyError, ValueError, FileExistsError) as e:
        Console(stderr=True).print(f"[red]error:[/red] {e.args[0] if isinstance(e, KeyError) else e}")
        raise typer.Exit(2) from e
    t = result.timings
    console.print(f"wrote {out}: {len(result.info['parts'])} parts, {views}+{test_views} views/state at {res}px, "
                  f"noise {noise}{', regions' if regions else ''}  ({t['total']:.1f} s: export {t['export']:.1f}, "
                  f"render {t['render']:.1f}, write {t['write']:.1f})")
    console.print(joint_summary_from_info(result.info))


def _object(name: str | None, random_seed: int | None, family: str | None, material: str | None,
            settings: SynthSettings, params: dict):
    """The procedural object NAME, or the random object of ``random_seed`` (``--material`` forces its body
    material, ``object.*`` are family options)."""
    from benchgen import families, procedural  # slow: trimesh

    if random_seed is None:
        return procedural.make(name, seed=settings.seed, scale=settings.scale, material=settings.material,
                               **_numbers(params))
    forced = {"material": material} if material else {}
    return families.make_random(random_seed, family, scale=settings.scale, **{**forced, **params})


def _settings(sets: list[str], flags: dict) -> tuple[SynthSettings, dict]:
    """(SynthSettings, object parameters as given: strings) from the flags and ``--set`` overrides (unknown
    sections or fields raise ValueError)."""
    table = parse_set(sets)
    unknown = sorted(set(table) - {"synth", "noise", "object"})
    if unknown:
        raise ValueError(f"--set sections {unknown} unknown; use synth.*, noise.* or object.*")
    settings = apply_overrides(SynthSettings(**flags), table.get("synth"))
    noise = apply_overrides(noise_preset(settings.noise) if isinstance(settings.noise, str) else settings.noise,
                            table.get("noise"))
    settings = dataclasses.replace(settings, noise=noise if isinstance(noise, NoiseSettings) else settings.noise)
    return settings, dict(table.get("object") or {})


def _numbers(params: dict) -> dict:
    """Procedural parameters (``object.PARAM=V``) as numbers."""
    out = {}
    for k, v in params.items():
        try:
            out[k] = float(v)
        except ValueError as e:
            raise ValueError(f"object.{k}: not a number ({v!r})") from e
    return out


def joint_summary_from_info(info: dict) -> str:
    """One line per joint of a synth.json: its motion start → end (a joint that does not move is static in gt/)."""
    out = []
    for j in info["joints"]:
        a, b = j["state_values"]["start"], j["state_values"]["end"]
        still = "  (does not move: static in gt/)" if a == b else ""
        if j["type"] == "revolute":
            out.append(f"  {j['name']}: revolute {math.degrees(a):.1f}° → {math.degrees(b):.1f}°{still}")
        else:
            out.append(f"  {j['name']}: prismatic {a:.3f} → {b:.3f}{still}")
    return "\n".join(out)
