"""``gear-twin batch``: many captures, each built into OUT/<name>/ exactly as ``gear-twin build`` would.

The Python API (also behind ``gear-twin bench suite``)::

    jobs = plan_jobs(expand_inputs(["data/*"]), "out/", ("--preset", "fast"))
    summary = run_batch(jobs, BatchOptions(workers=2, summary_dir="out/"))   # -> BatchSummary

``run_batch`` skips objects whose folder already holds a finished asset (build.json) unless
``overwrite`` (so a stopped batch resumes), runs the rest on the in-process pool or on Ray
(``gear_twin.batch_backends``), records every failure in its row and goes on, and writes
batch.json + batch.md. Each row carries the object's build.json.
"""
from __future__ import annotations

import glob
import os
import time
from typing import Callable, Iterable, Optional, Sequence

from gear.errors import InputError
from gear_twin.batch_backends import run_pool, run_ray
from gear_twin.batch_model import (BatchOptions, BatchSummary, Job, Row, previous_rows, read_build, skipped_row,
                                   write_summary)

RESERVED = ("logs",)
"""Names of OUT/ entries the batch writes itself (logs/NAME.log): no object gets them."""
GLOB_CHARS = "*?["


def _list_file(path: str) -> list[str]:
    """Folders (or globs) listed in a text file, one a line; '#' comments and blank lines are skipped;
    relative entries are relative to the file's folder."""
    base = os.path.dirname(os.path.abspath(path))
    with open(path) as f:
        lines = [ln.split("#", 1)[0].strip() for ln in f]
    return [ln if os.path.isabs(ln) else os.path.join(base, ln) for ln in lines if ln]


def _expand_one(item: str, in_list: bool) -> list[str]:
    if any(c in item for c in GLOB_CHARS):
        hits = sorted(p for p in glob.glob(item) if os.path.isdir(p))
        if not hits:
            raise InputError(f"{item!r} matches no folder")
        return hits
    if os.path.isfile(item) and not in_list:
        return [p for entry in _list_file(item) for p in _expand_one(entry, True)]
    return [item]  # a capture folder, or a missing one: recorded as that object's failure


def expand_inputs(inputs: Iterable[str]) -> list[str]:
    """INPUTS -> capture folders (absolute, in order, each once): folders as given, globs (folders they
    match, sorted), and text files listing folders or globs one a line. Raises InputError when a glob
    matches nothing or nothing is left."""
    out, seen = [], set()
    for item in inputs:
        for p in _expand_one(item, False):
            key = os.path.realpath(p)
            if key not in seen:
                seen.add(key)
                out.append(os.path.abspath(p))
    if not out:
        raise InputError("no capture folder given")
    return out


def unique_names(paths: Sequence[str], reserved: Sequence[str] = RESERVED) -> list[str]:
    """One name per capture: its folder name; where two collide, more of the path ('cabinet_seed0'),
    then a numeric suffix."""
    parts = [[p for p in os.path.normpath(os.path.abspath(x)).split(os.sep) if p] or ["capture"] for x in paths]
    depth = [1] * len(paths)
    while True:
        names = ["_".join(p[-d:]) for p, d in zip(parts, depth)]
        clash = [i for i, n in enumerate(names) if (names.count(n) > 1 or n in reserved) and depth[i] < len(parts[i])]
        if not clash:
            break
        for i in clash:
            depth[i] += 1
    out, used = [], set(reserved)
    for n in names:
        name, k = n, 2
        while name in used:
            name, k = f"{n}-{k}", k + 1
        used.add(name)
        out.append(name)
    return out


def plan_jobs(captures: Sequence[str], out_root: str, args: Sequence[str] = ()) -> list[Job]:
    """A job per capture: OUT/<name>/ receives its build, OUT/logs/<name>.log its terminal output."""
    root = os.path.abspath(out_root)
    if os.path.exists(root) and not os.path.isdir(root):
        raise InputError(f"-o {out_root!r} exists and is not a folder")
    names = unique_names(captures)
    return [Job(n, os.path.abspath(c), os.path.join(root, n), tuple(args), os.path.join(root, "logs", f"{n}.log"))
            for n, c in zip(names, captures)]


def _check_jobs(jobs: Sequence[Job], options: BatchOptions) -> None:
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise InputError(f"job names must be unique, got {sorted(n for n in set(names) if names.count(n) > 1)}")
    if options.device not in ("cpu", "cuda"):
        raise InputError(f"--device must be cpu or cuda, got {options.device!r}")
    for what, v in (("-j", options.workers), ("--threads", options.threads)):
        if v is not None and v < 1:
            raise InputError(f"{what} must be >= 1, got {v}")


def _load() -> str:
    try:
        return "load average %.1f %.1f %.1f" % os.getloadavg()
    except OSError:
        return ""


def run_batch(jobs: Sequence[Job], options: BatchOptions,
              on_row: Optional[Callable[[Row], None]] = None) -> BatchSummary:
    """Build every job (see module doc); ``on_row`` is called as each object's row is known (skipped
    ones first). Raises InputError for unusable options (before any build)."""
    _check_jobs(jobs, options)
    on_row = on_row or (lambda row: None)
    t0, run_id = time.perf_counter(), f"{os.getpid()}-{time.time():.0f}"
    prev = previous_rows(options.summary_dir)
    rows, todo = {}, []
    for job in jobs:
        build = None if options.overwrite else read_build(job.out_dir)
        if build is None:
            todo.append(job)
        else:
            rows[job.name] = skipped_row(job, build, prev.get(job.name))
            on_row(rows[job.name])
    backend, interrupted = "nothing to build", False
    if todo:
        runner = run_ray if options.ray else run_pool
        built, backend, interrupted = runner(todo, options, run_id, on_row)
        rows.update((r.name, r) for r in built)
    summary = BatchSummary(tuple(rows[j.name] for j in jobs), backend, round(time.perf_counter() - t0, 2),
                           interrupted, _load())
    if options.summary_dir:
        write_summary(summary, options.summary_dir)
    return summary
