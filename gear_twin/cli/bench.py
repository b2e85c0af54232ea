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

import typer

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
