"""What a batch is made of: the jobs it runs, its options, one row per object, and the summary.

A job names a capture folder, its output folder and the extra ``gear-twin build`` arguments; running it
gives a ``Row`` (verdict, exit code, one-line reason, log path, wall time, peak memory and the object's
build.json). ``BatchSummary`` holds every row and writes OUT/batch.json and OUT/batch.md. Nothing here
runs a build (that is ``gear_twin.batch_backends``): this module is plain data, cheap to import in a
Ray worker.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from typing import Optional

PASSED = "passed"
"""Exit 0: the asset was written and passed its check."""
CHECK_FAILED = "check failed"
"""Exit 1 with build.json: the asset was written but failed its check."""
UNUSABLE = "unusable input"
"""Exit 2: the build rejected its input before heavy work (one clear message)."""
ERROR = "error"
"""Any other exit (a crash): no asset."""
INTERRUPTED = "interrupted"
"""Exit 130: Ctrl-C; the partial output was removed."""
LOST = "lost"
"""The process building it died from a signal (killed, out of memory) on every allowed attempt."""
NOT_RUN = "not run"
"""The batch was interrupted before this object started."""
BUILT = (PASSED, CHECK_FAILED)
"""Verdicts that leave an asset in the object's folder."""


@dataclass(frozen=True)
class Job:
    """One capture to build, as ``gear-twin build CAPTURE -o OUT_DIR/asset.urdf ARGS...`` would."""

    name: str
    """The object's name in the summary (unique within a batch)."""
    capture: str
    """Capture folder (absolute path: a Ray worker may run elsewhere)."""
    out_dir: str
    """Output folder of this object (absolute); receives everything ``gear-twin build`` writes."""
    args: tuple[str, ...] = ()
    """Extra ``gear-twin build`` arguments, e.g. ("--preset", "fast", "--seed", "3", "--set", "em.iterations=50")."""
    log: str = ""
    """File receiving the build's terminal output; '' = LOGS/NAME.log beside OUT_DIR (``job_log``)."""


def job_log(job: Job) -> str:
    """Where the job's terminal output goes: ``job.log`` or ``<parent of out_dir>/logs/<name>.log``."""
    return job.log or os.path.join(os.path.dirname(job.out_dir), "logs", f"{job.name}.log")


@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs (the same for every object; per-object build flags go in ``Job.args``)."""

    workers: Optional[int] = None
    """Objects built at once (``-j``). Local pool: default max(1, CPUs // 2); Ray: default no cap (the
    cluster's free CPUs decide)."""
    threads: Optional[int] = None
    """Threads of each build, and the CPUs each Ray task declares. Default: local pool CPUs // workers;
    Ray: cluster CPUs // workers (at most one node's CPUs) when ``workers`` is set, else 1."""
    ray: Optional[str] = None
    """None: the in-process pool. 'local': start a local Ray instance; 'auto' or an address: join a cluster."""
    device: str = "cpu"
    """``--device`` of every build; 'cuda' makes each Ray task declare one GPU."""
    overwrite: bool = False
    """Rebuild objects whose folder already holds a finished asset (else they are skipped, i.e. resumed)."""
    retries: int = 2
    """How often an object whose build process died from a signal (a lost worker) is tried again; a build
    that exits (0, 1, 2, ...) is a result and never retried."""
    summary_dir: Optional[str] = None
    """Folder receiving batch.json and batch.md (None: write no summary files)."""


@dataclass(frozen=True)
class Row:
    """The outcome of one object."""

    name: str
    """The job's name."""
    capture: str
    """Capture folder."""
    out_dir: str
    """Output folder."""
    verdict: str
    """One of PASSED, CHECK_FAILED, UNUSABLE, ERROR, INTERRUPTED, LOST, NOT_RUN."""
    exit_code: Optional[int]
    """The build's exit code (negative: killed by that signal; None: never ran)."""
    reason: str
    """One line: why it failed (or 'check passed')."""
    log: str
    """The build's terminal output."""
    wall_s: Optional[float] = None
    """Wall seconds of the build process (the last attempt)."""
    peak_mb: Optional[float] = None
    """Peak resident memory of the build process, MB (the last attempt)."""
    attempts: int = 0
    """Build processes started for it in this batch (> 1 after a lost worker)."""
    skipped: bool = False
    """Its folder already held a finished asset: not rebuilt (resume); the row comes from its build.json."""
    host: str = ""
    """Machine that built it."""
    build: Optional[dict] = None
    """The object's build.json (None when no asset was written)."""

    @property
    def built(self) -> bool:
        return self.verdict in BUILT

    @property
    def joint_types(self) -> list[str]:
        return [j.get("type", "?") for j in (self.build or {}).get("joints", [])]

    @property
    def parts(self) -> Optional[int]:
        """Movable parts (one per joint); None without an asset."""
        return len(self.joint_types) if self.build is not None else None

    @property
    def build_s(self) -> Optional[float]:
        """The build's own time (build.json timings: 'total', else the time up to its report)."""
        timings = (self.build or {}).get("timings", {})
        t = timings.get("total", timings.get("total_before_report"))
        return float(t) if t is not None else None

    @property
    def report(self) -> Optional[str]:
        """report.html of the object, when it was written."""
        path = os.path.join(self.out_dir, "report.html")
        return path if self.build is not None else None

    def to_dict(self) -> dict:
        return {**asdict(self), "parts": self.parts, "joint_types": self.joint_types, "build_s": self.build_s,
                "report": self.report}


def read_build(out_dir: str) -> Optional[dict]:
    """The object's build.json, or None when its folder holds no finished asset."""
    path = os.path.join(out_dir, "build.json")
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _log_reason(log_text: str, code: Optional[int]) -> str:
    """The one-line reason of a build that wrote no asset, from its terminal output."""
    lines = [ln.strip() for ln in log_text.splitlines() if ln.strip() and not ln.startswith("=== gear-twin batch")]
    errors = [i for i, ln in enumerate(lines) if ln.startswith("error:")]
    if errors:  # the build's one message, with its '- detail' lines folded in
        i = errors[-1]
        details = [ln[2:] for ln in lines[i + 1:i + 4] if ln.startswith("- ")]
        return " ".join([lines[i][len("error:"):].strip(), "; ".join(details)]).strip()
    if code == 130:
        return "interrupted (the partial output was removed)"
    return lines[-1] if lines else f"exit code {code}, no output"


def classify(code: int, build: Optional[dict], log_text: str) -> tuple[str, str]:
    """(verdict, one-line reason) of a finished build process from its exit code, build.json and log."""
    if code in (0, 1) and build is not None:
        failures = build.get("failures") or []
        if code == 0 and build.get("status") == "passed":
            return PASSED, "check passed"
        return CHECK_FAILED, (f"{len(failures)} check(s) failed: {failures[0]}" if failures else "check failed")
    verdict = {2: UNUSABLE, 130: INTERRUPTED}.get(code, ERROR)
    return verdict, _log_reason(log_text, code)[:300]


def skipped_row(job: Job, build: dict, previous: Optional[dict] = None) -> Row:
    """Row of an object whose folder already holds a finished asset (``previous``: its row in the last
    batch.json, which keeps that run's wall time, peak memory and log)."""
    prev = previous if previous and previous.get("out_dir") == job.out_dir else {}
    ok = build.get("status") == "passed"
    failures = build.get("failures") or []
    return Row(job.name, job.capture, job.out_dir, PASSED if ok else CHECK_FAILED, 0 if ok else 1,
               "already built: " + ("check passed" if ok else f"{len(failures)} check(s) failed"),
               prev.get("log") or job_log(job), prev.get("wall_s"), prev.get("peak_mb"), 0, True,
               prev.get("host", ""), build)


@dataclass(frozen=True)
class BatchSummary:
    """Every object's row, in job order, and how the batch ran."""

    rows: tuple[Row, ...]
    """One per job."""
    backend: str
    """How it ran, e.g. 'local pool: 2 workers x 1 thread' or 'ray local: 2 CPUs, 1 per object'."""
    wall_s: float
    """Wall seconds of the whole batch."""
    interrupted: bool = False
    """Ctrl-C stopped it (rows not started are NOT_RUN)."""
    load: str = ""
    """The machine's load average when the batch ended (timings on a loaded machine say so)."""

    def counts(self) -> dict[str, int]:
        """Objects per verdict, plus built / failed / total."""
        out = {v: 0 for v in (PASSED, CHECK_FAILED, UNUSABLE, ERROR, INTERRUPTED, LOST, NOT_RUN)}
        for r in self.rows:
            out[r.verdict] = out.get(r.verdict, 0) + 1
        built = sum(r.built for r in self.rows)
        return {**out, "built": built, "failed": len(self.rows) - built, "total": len(self.rows)}

    @property
    def exit_code(self) -> int:
        """0: every object passed; 1: some object did not; 130: interrupted."""
        if self.interrupted:
            return 130
        return 0 if all(r.verdict == PASSED for r in self.rows) else 1

    def to_dict(self) -> dict:
        return {"backend": self.backend, "wall_s": self.wall_s, "interrupted": self.interrupted, "load": self.load,
                "counts": self.counts(), "rows": [r.to_dict() for r in self.rows]}

    def markdown(self) -> str:
        """The summary table (one line per object) with a header line on how the batch ran."""
        c = self.counts()
        head = (f"# gear-twin batch: {c['total']} objects, {c['passed']} passed, {c['check failed']} check failed, "
                f"{c['failed']} failed{' (interrupted)' if self.interrupted else ''}\n\n"
                f"{self.backend}; wall {self.wall_s:.1f} s{'; ' + self.load if self.load else ''}\n\n")
        cols = ["object", "verdict", "exit", "parts", "joints", "wall s", "build s", "peak MB", "tries", "report",
                "reason", "log"]
        lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        fmt = lambda x, spec="": "" if x is None else format(x, spec)  # noqa: E731
        for r in self.rows:
            cells = [r.name, r.verdict + (" (skipped)" if r.skipped else ""), fmt(r.exit_code), fmt(r.parts),
                     ", ".join(r.joint_types), fmt(r.wall_s, ".1f"), fmt(r.build_s, ".1f"), fmt(r.peak_mb, ".0f"),
                     str(r.attempts), r.report or "", r.reason, r.log]
            lines.append("| " + " | ".join(str(x).replace("|", "\\|") for x in cells) + " |")
        return head + "\n".join(lines) + "\n"


def write_summary(summary: BatchSummary, folder: str) -> tuple[str, str]:
    """Write folder/batch.json and folder/batch.md; returns their paths."""
    os.makedirs(folder, exist_ok=True)
    js, md = os.path.join(folder, "batch.json"), os.path.join(folder, "batch.md")
    with open(js, "w") as f:
        json.dump(summary.to_dict(), f, indent=2, default=str)
    with open(md, "w") as f:
        f.write(summary.markdown())
    return js, md


def previous_rows(folder: Optional[str]) -> dict[str, dict]:
    """Rows of the last batch.json in ``folder`` by object name (to keep skipped objects' timings)."""
    if not folder:
        return {}
    try:
        with open(os.path.join(folder, "batch.json")) as f:
            return {r["name"]: r for r in json.load(f).get("rows", [])}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


@dataclass
class Tally:
    """Running counts for a progress display: built / failed / remaining."""

    total: int
    built: int = 0
    passed: int = 0
    failed: int = 0
    rows: list = field(default_factory=list)

    def add(self, row: Row) -> None:
        self.rows.append(row)
        self.built += row.built
        self.passed += row.verdict == PASSED
        self.failed += not row.built

    @property
    def remaining(self) -> int:
        return self.total - self.built - self.failed
