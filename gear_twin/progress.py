"""Progress of a long command, one line per stage: a live rich display (spinner, what it is doing,
elapsed) on a terminal; plain lines as each stage starts / reports / ends otherwise (logs, CI,
``make demo | tee``)."""
from __future__ import annotations

import time

from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn


class StageProgress:
    """One line per stage: a live rich display (spinner, what it is doing, elapsed) on a terminal; plain
    lines as each stage starts / reports / ends otherwise (logs, CI, ``make demo | tee``)."""

    def __init__(self, console):
        self.console = console
        self.live = console.is_terminal
        self.progress = Progress(SpinnerColumn(), TextColumn("{task.fields[stage]:<12}"), TextColumn("{task.description}"),
                                 TimeElapsedColumn(), console=console, transient=False) if self.live else None
        self.tasks: dict[str, int] = {}
        self.timings: dict[str, float] = {}
        self._t0: dict[str, float] = {}

    def __enter__(self):
        if self.live:
            self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        return self.progress.__exit__(*exc) if self.live else None

    def _line(self, stage: str, what: str) -> None:
        self.console.print(f"{stage:<12} {what}", markup=False, highlight=False)

    def start(self, stage: str, what: str = "") -> None:
        self._t0[stage] = time.perf_counter()
        if self.live:
            self.tasks[stage] = self.progress.add_task(what, total=1, stage=stage)
        else:
            self._line(stage, what)

    def say(self, stage: str, what: str) -> None:
        if self.live:
            self.progress.update(self.tasks[stage], description=str(what)[:100])
        else:
            self._line(stage, f"  {what}")

    def done(self, stage: str, what: str = "done") -> None:
        self.timings[stage] = time.perf_counter() - self._t0[stage]
        if self.live:
            self.progress.update(self.tasks[stage], description=what, completed=1)
        else:
            self._line(stage, f"{what} ({self.timings[stage]:.1f} s)")
