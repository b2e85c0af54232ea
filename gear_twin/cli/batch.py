"""`gear-twin batch INPUTS... -o OUT/`: build many captures, each into OUT/<name>/ as `gear-twin build`
would, on a local pool of worker processes or on Ray (``gear_twin.batch``; this module is its command
line and its progress display)."""
from __future__ import annotations

import os
from typing import List, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from gear.errors import InputError
from gear_twin.batch import BatchOptions, expand_inputs, plan_jobs, run_batch
from gear_twin.batch_model import BUILT, PASSED, Row, Tally
from gear_twin.cli.app import QUIET, VERBOSE, app, setup_logging


class BatchProgress:
    """Objects done (asset written) / failed / remaining: a live bar on a terminal, and one line per
    finished object (the only output when not a terminal: logs, CI)."""

    def __init__(self, console: Console, total: int):
        self.console, self.tally = console, Tally(total)
        self.bar = Progress(TextColumn("batch"), BarColumn(), TextColumn("{task.fields[counts]}"), TimeElapsedColumn(),
                            console=console, transient=True) if console.is_terminal else None
        self.task = self.bar.add_task("batch", total=total, counts=self._counts()) if self.bar else None

    def _counts(self) -> str:
        t = self.tally
        return f"done {t.built} ({t.passed} passed) · failed {t.failed} · remaining {t.remaining}"

    def __enter__(self):
        if self.bar:
            self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        return self.bar.__exit__(*exc) if self.bar else None

    def __call__(self, row: Row) -> None:
        self.tally.add(row)
        colour = "green" if row.verdict == PASSED else "yellow" if row.verdict in BUILT else "red"
        took = f", {row.wall_s:.0f} s" if row.wall_s is not None and not row.skipped else ""
        mem = f", {row.peak_mb:.0f} MB" if row.peak_mb is not None and not row.skipped else ""
        n = len(self.tally.rows)
        self.console.print(f"[{n}/{self.tally.total}] {escape(row.name)}: [{colour}]{row.verdict}[/{colour}]"
                           f"{' (skipped)' if row.skipped else ''}{took}{mem} — {escape(row.reason)}"
                           + ("" if row.built else f" (log: {escape(row.log)})"), highlight=False)
        if self.bar:
            self.bar.update(self.task, advance=1, counts=self._counts())
        else:
            self.console.print(f"  {self._counts()}", highlight=False)


def _build_args(preset: str, sets: List[str], seed: Optional[int], num_parts: Optional[int]) -> list[str]:
    """The flags every object's `gear-twin build` gets (a preset file by absolute path: a worker may run
    in another folder)."""
    args = ["--preset", os.path.abspath(preset) if os.path.isfile(preset) else preset]
    args += [f"--set={s}" for s in sets]
    args += ["--seed", str(seed)] if seed is not None else []
    args += ["--num-parts", str(num_parts)] if num_parts is not None else []
    return args


@app.command()
def batch(
    inputs: List[str] = typer.Argument(..., help="Capture folders, globs (quote them), or text files listing "
                                       "folders one a line."),
    out: str = typer.Option(..., "-o", "--out", help="Output folder: OUT/<name>/ per object, OUT/logs/, "
                            "OUT/batch.md and OUT/batch.json."),
    jobs: Optional[int] = typer.Option(None, "-j", "--jobs", help="Objects built at once (local pool default: "
                                       "CPUs / 2; Ray default: as many as the cluster's CPUs allow)."),
    threads: Optional[int] = typer.Option(None, "--threads", help="Threads per build = CPUs each Ray task "
                                          "declares (default: CPUs / -j)."),
    ray: Optional[str] = typer.Option(None, "--ray", help="Run on Ray: local (start an instance here), auto or "
                                      "an address (join a cluster). Needs the batch extra: pip install 'gear-twin\\[batch]'."),
    preset: str = typer.Option("fast", "--preset", help="fast | paper | a TOML file, for every object."),
    num_parts: Optional[int] = typer.Option(None, "--num-parts", help="Movable parts K of every object "
                                            "(estimated per object if omitted)."),
    device: str = typer.Option("cpu", "--device", help="cpu | cuda (each Ray task then declares one GPU)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed for every stage of every object."),
    set_: List[str] = typer.Option([], "--set", help="Override one setting for every object: section.field=value "
                                   "(repeatable), as in `gear-twin build`."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Rebuild objects that already have a finished asset "
                                   "(default: skip them, so a stopped batch resumes)."),
    retries: int = typer.Option(2, "--retries", help="Retries of an object whose worker died (a build that "
                                "fails is recorded, not retried)."),
    verbose: bool = VERBOSE,
    quiet: bool = QUIET,
) -> None:
    """Build many captures (each as `gear-twin build` would) and write a summary table."""
    quiet = setup_logging(verbose, quiet)
    from gear_twin.build import resolve_settings  # slow: torch, simulators; keeps --help instant

    console = Console(stderr=True, soft_wrap=True, quiet=quiet)
    final = Console(stderr=True, soft_wrap=True)  # errors and the result line show even with -q
    try:
        resolve_settings(preset, set_, seed, num_parts, "cpu")  # one clear error for a bad flag, not one per object
        job_list = plan_jobs(expand_inputs(inputs), out, _build_args(preset, set_, seed, num_parts))
        opts = BatchOptions(jobs, threads, ray, device, overwrite, retries, os.path.abspath(out))
        with BatchProgress(console, len(job_list)) as progress:
            summary = run_batch(job_list, opts, progress)
    except InputError as e:
        final.print(f"[red]error:[/red] {escape(str(e))}", highlight=False)
        raise typer.Exit(2) from e
    except KeyboardInterrupt:
        final.print("[red]interrupted[/red] before the first build started")
        raise typer.Exit(130)
    c = summary.counts()
    console.print(f"{summary.backend}; wall {summary.wall_s:.1f} s; {summary.load}", highlight=False)
    colour = "green" if summary.exit_code == 0 else "red"
    final.print(f"[{colour}]batch[/{colour}]: {c['total']} objects, {c['passed']} passed, {c['check failed']} check "
                f"failed, {c['failed']} failed{' (interrupted)' if summary.interrupted else ''}; summary "
                f"{escape(os.path.join(os.path.abspath(out), 'batch.md'))}", highlight=False)
    raise typer.Exit(summary.exit_code)
