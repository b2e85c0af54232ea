"""`gear-twin bench ...`: benchmark commands that print a table.

``bench`` is a typer sub-app (``bench_app``). To add ``gear-twin bench em`` from your own module::

    from gear_twin.cli.bench import bench_app

    @bench_app.command("em")
    def bench_em(...):
        ...  # import the benchmark module inside the function (slow imports stay out of --help)

and make sure that module is imported by gear_twin/cli/__init__.py (every command module already is).
"""
from __future__ import annotations

import os
from typing import List, Optional

import typer

from gear_twin.bench.options import SuiteOptions
from gear_twin.cli.app import QUIET, VERBOSE, app, setup_logging

bench_app = typer.Typer(help="Benchmarks: print timing / memory tables.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.replace(" ", "").split(",") if x]


@bench_app.command("render")
def bench_render_cmd(
    surfels: str = typer.Option("5000,20000,50000", help="Comma-separated surfel counts."),
    res: str = typer.Option("128,160,256", help="Comma-separated square image sizes."),
    backend: list[str] = typer.Option(None, "--backend", "-b",
                                      help="Backend(s) to run (default: every available one)."),
    repeats: int = typer.Option(5, help="Timed repeats per configuration (median reported)."),
    threads: int = typer.Option(0, help="torch.set_num_threads (0: leave torch's default)."),
    torch_max_surfels: int = typer.Option(20000, help="Skip the slow torch backend above this many surfels."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
):
    """ms per forward + backward and peak memory of gear.render.render on a synthetic sphere object."""
    setup_logging(verbose, quiet)
    import torch  # slow: 1-2 s import; keeps --help instant

    from gear_twin.bench.render import available_backends, bench_render  # slow: torch + the renderer

    if threads:
        torch.set_num_threads(threads)
    names = backend or available_backends()
    try:
        load = "load average %.1f %.1f %.1f" % os.getloadavg()
    except OSError:
        load = ""
    typer.echo(f"# gear-twin bench render: torch {torch.__version__}, {torch.get_num_threads()} threads, "
               f"{os.cpu_count()} CPUs, {load}")
    typer.echo(f"{'backend':8} {'surfels':>8} {'res':>5} {'fwd ms':>9} {'bwd ms':>9} {'fwd+bwd ms':>11} "
               f"{'cpu ms':>8} {'peak MB':>8} {'alpha':>6}")
    for name in names:
        device = "cuda" if name == "gsplat" else "cpu"
        for n in _ints(surfels):
            if name == "torch" and n > torch_max_surfels:
                typer.echo(f"{name:8} {n:8d}  (skipped: > --torch-max-surfels {torch_max_surfels})")
                continue
            for r in _ints(res):
                b = bench_render(n, r, name, repeats=repeats, device=device)
                typer.echo(f"{b.backend:8} {n:8d} {r:5d} {b.forward_ms:9.1f} {b.backward_ms:9.1f} {b.total_ms:11.1f} "
                           f"{b.cpu_ms:8.1f} {b.peak_mb:8.1f} {b.coverage:6.2f}")


_S = SuiteOptions()
# options that `bench suite` and `bench init` share (the same objects, as VERBOSE / QUIET)
SPLIT = typer.Option(_S.split, "--split", help="dev (tune on it) | test (report only).")
N_OBJECTS = typer.Option(_S.n, "--n", help="Objects, spread evenly over the families.")
FAMILIES = typer.Option(None, "--families", help="Families to draw from (repeatable; default all).")
OBJECTS = typer.Option(None, "--objects", help="Score existing capture folders instead (repeatable).")
SYNTH_ARG = typer.Option(None, "--synth-arg", help="Extra gear-twin synth flag, e.g. --synth-arg=--res=128.")


@bench_app.command("suite")
def bench_suite_cmd(
    out: str = typer.Option(..., "-o", "--out", help="Output folder (captures/, builds/, suite.md, suite.json)."),
    split: str = SPLIT,
    n: int = N_OBJECTS,
    families: Optional[List[str]] = FAMILIES,
    objects: Optional[List[str]] = OBJECTS,
    noise: str = typer.Option(_S.noise, "--noise", help="Capture noise: none | realistic (robustness bounds)."),
    preset: str = typer.Option(_S.preset, "--preset", help="Build preset."),
    set_: Optional[List[str]] = typer.Option(None, "--set", help="Extra --set flag for every build (repeatable)."),
    synth_arg: Optional[List[str]] = SYNTH_ARG,
    jobs: int = typer.Option(_S.jobs, "-j", "--jobs", help="Objects built at once."),
    ray: Optional[str] = typer.Option(_S.ray, "--ray", help="Build as Ray tasks: local | auto | ADDRESS."),
    overwrite: bool = typer.Option(_S.overwrite, "--overwrite", help="Rebuild objects that already have a build."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
):
    """Synthesize a split of the random families, build each with the defaults, score it: one table."""
    setup_logging(verbose, quiet)
    from gear_twin.bench.suite import run_suite  # slow: the build machinery and metrics

    o = SuiteOptions(split=split, n=n, families=tuple(families) if families else None, objects=tuple(objects or ()),
                     noise=noise, preset=preset, sets=tuple(set_ or ()), synth_args=tuple(synth_arg or ()), jobs=jobs,
                     ray=ray, overwrite=overwrite)
    try:
        run = run_suite(o, out, say=typer.echo)
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from e
    s = run.summary
    typer.echo(f"success {s['success']}% of {s['scored']} (single {s['success_single']}%, 2+ {s['success_multi']}%); "
               f"check agrees {s['check_agreement']}%; wrote {os.path.join(out, 'suite.md')}")


@bench_app.command("init")
def bench_init_cmd(
    out: str = typer.Option(..., "-o", "--out", help="Output folder (captures/, init.md, init.json)."),
    split: str = SPLIT,
    n: int = N_OBJECTS,
    families: Optional[List[str]] = FAMILIES,
    objects: Optional[List[str]] = OBJECTS,
    noise: str = typer.Option(_S.noise, "--noise", help="Capture noise: none | realistic."),
    preset: str = typer.Option(_S.preset, "--preset", help="Preset whose [init] tables apply."),
    set_: Optional[List[str]] = typer.Option(None, "--set", help="init.FIELD=V override (repeatable)."),
    synth_arg: Optional[List[str]] = SYNTH_ARG,
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
):
    """The coarse init alone on a split (seconds per object, not a build's minutes), scored: one table."""
    setup_logging(verbose, quiet)
    from gear_twin.bench.init import bench_init  # slow: the init and the metrics

    o = SuiteOptions(split=split, n=n, families=tuple(families) if families else None, objects=tuple(objects or ()),
                     noise=noise, preset=preset, sets=tuple(set_ or ()), synth_args=tuple(synth_arg or ()))
    try:
        run = bench_init(o, out, say=typer.echo)
    except (ValueError, FileNotFoundError) as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from e
    s = run["summary"]
    typer.echo(f"init right on {s['right']}% of {s['objects']} (single {s['right_single']}%, 2+ {s['right_multi']}%); "
               f"median {s['median_seconds']} s; wrote {os.path.join(out, 'init.md')}")


@bench_app.command("env")
def bench_env_cmd(
    assets: List[str] = typer.Argument(..., help="Asset folder(s), or folders of them."),
    steps: int = typer.Option(2000, "--steps", help="Environment steps timed per configuration."),
    render_steps: int = typer.Option(200, "--render-steps", help="Steps timed with rendering."),
    policy: bool = typer.Option(False, "--policy", help="Run the scripted handle opener on every asset instead."),
    target: str = typer.Option("open", "--target", help="--policy target: open | closed | a fraction of the range."),
    all_joints: bool = typer.Option(False, "--all-joints", help="--policy: every graspable joint, not the first."),
    seed: int = typer.Option(0, "--seed"),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
):
    """GearTwin/Articulate-v0 steps/s on one core (with / without rendering), or --policy: opener success."""
    setup_logging(verbose, quiet)
    from gear_twin.bench import env as bench  # optional: gymnasium (the envs extra) and MuJoCo

    folders = bench.expand(assets)
    if policy:
        tgt = target if target in ("open", "closed") else float(target)
        typer.echo("\n".join(bench.opener_table(bench.open_all(folders, tgt, seed, all_joints=all_joints))))
        return
    cpu = bench.pin_to_one_core()
    rates = [bench.step_rate(a, steps, False, seed) for a in folders]
    rates += [bench.step_rate(a, render_steps, True, seed) for a in folders]
    typer.echo("\n".join(bench.rate_table(rates, cpu)))
