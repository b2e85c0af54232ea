"""Where a batch's builds run: a pool of child processes on this machine, or Ray tasks on a cluster.

Either way one object is one child process, ``python -m gear_twin.batch_child build ...`` (the same code
path as ``gear-twin build``), with OMP/MKL/OpenBLAS limited to its share of threads. Its exit code, wall
time and peak memory (``os.wait4``) make the object's row; its terminal output goes to the object's log.
A child that dies from a signal (a killed worker, the OOM killer) raises ``LostWorker``: the pool tries
it again, Ray retries it (``max_retries`` for a dead Ray worker, ``retry_exceptions`` for a dead child);
a build that exits (0 passed, 1 check failed, 2 unusable input, other: crash) is a result, never retried.
"""
from __future__ import annotations

import glob
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from typing import Callable, Optional, Sequence

from gear.errors import InputError
from gear_twin.batch_model import (ERROR, INTERRUPTED, LOST, NOT_RUN, BatchOptions, Job, Row, classify, job_log,
                                   read_build)

THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS")
"""Thread-count variables set to each build's share (torch's intra-op pool follows OMP_NUM_THREADS)."""
HEADER = "=== gear-twin batch"
"""Start of the line written to an object's log before each attempt."""
OnRow = Callable[[Row], None]


class LostWorker(RuntimeError):
    """The process building an object died from a signal: a system failure, retried."""


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def child_command(job: Job, device: str, overwrite: bool) -> list[str]:
    """The build of one object, as a command line run by this machine's (or Ray worker's) Python."""
    return [sys.executable, "-m", "gear_twin.batch_child", "build", job.capture,
            "-o", os.path.join(job.out_dir, "asset.urdf"), *job.args, "--device", device,
            *(["--overwrite"] if overwrite else [])]


def _open_log(path: str, run_id: str):
    """The object's log, truncated on its first attempt of this batch run; returns (file, attempt number)."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tag = f"{HEADER} {run_id} "
    try:
        with open(path) as f:
            attempt = 1 + sum(line.startswith(tag) for line in f)
    except OSError:
        attempt = 1
    return open(path, "a" if attempt > 1 else "w"), attempt


def _remove_stale_partials(out_dir: str) -> None:
    """A killed attempt leaves its hidden staging folder ('.NAME.partial-*') beside OUT_DIR: remove it."""
    parent, name = os.path.dirname(out_dir), os.path.basename(out_dir)
    for p in glob.glob(os.path.join(glob.escape(parent), f".{glob.escape(name)}.partial-*")):
        shutil.rmtree(p, ignore_errors=True)


def _read(path: str) -> str:
    try:
        with open(path, errors="replace") as f:
            return f.read()
    except OSError:
        return ""


def tag_line(run_id: str, attempt: int) -> str:
    """The log line that opens an attempt (counted to number the next one)."""
    return f"{HEADER} {run_id} attempt {attempt}"


def build_one(job: Job, device: str, overwrite: bool, threads: int, run_id: str) -> Row:
    """Build one object in a child process and return its row. Raises LostWorker when the child died
    from a signal; on KeyboardInterrupt the child gets SIGINT (it removes its partial output) first."""
    log_path = job_log(job)
    log, attempt = _open_log(log_path, run_id)
    _remove_stale_partials(job.out_dir)
    cmd = child_command(job, device, overwrite)
    env = {**os.environ, **{v: str(threads) for v in THREAD_VARS}, "GEAR_TWIN_BATCH_PARENT": str(os.getpid())}
    with log:
        log.write(f"{tag_line(run_id, attempt)} on {socket.gethostname()} pid {os.getpid()}: {' '.join(cmd)}\n")
        log.flush()
        t0 = time.perf_counter()
        # a session of its own: a terminal's Ctrl-C reaches only the batch, which sends each build one SIGINT
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                start_new_session=True)
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        except KeyboardInterrupt:
            proc.send_signal(signal.SIGINT)
            proc.wait()
            raise
        proc.returncode = code = os.waitstatus_to_exitcode(status)
    wall, peak_mb = time.perf_counter() - t0, usage.ru_maxrss / 1024.0  # ru_maxrss: KiB on Linux
    if code < 0 and code != -signal.SIGINT:
        raise LostWorker(f"{job.name}: its build process (attempt {attempt}) died from signal "
                         f"{signal.Signals(-code).name} after {wall:.0f} s")
    build = read_build(job.out_dir)
    verdict, reason = classify(130 if code == -signal.SIGINT else code, build, _read(log_path))
    return Row(job.name, job.capture, job.out_dir, verdict, code, reason, log_path, round(wall, 2), round(peak_mb, 1),
               attempt, False, socket.gethostname(), build)


def failed_row(job: Job, verdict: str, reason: str, attempts: int = 0) -> Row:
    """Row of an object that has no build result (lost, not run, a failure of the batch machinery)."""
    first = str(reason).strip().splitlines()
    return Row(job.name, job.capture, job.out_dir, verdict, None, (first[0] if first else verdict)[:300],
               job_log(job), attempts=attempts)


def _pool_job(job: Job, opts: BatchOptions, threads: int, run_id: str, stop: threading.Event) -> Row:
    """One object in the local pool: attempts until a build process exits (at most 1 + retries)."""
    lost = None
    for attempt in range(1 + max(0, opts.retries)):
        if stop.is_set():
            return failed_row(job, NOT_RUN if lost is None else INTERRUPTED, "the batch was interrupted", attempt)
        try:
            return build_one(job, opts.device, opts.overwrite, threads, run_id)
        except LostWorker as e:
            lost = e
            logging.getLogger(__name__).warning("%s; retrying", e)
    return failed_row(job, LOST, f"{lost} (no retries left)", 1 + max(0, opts.retries))


def run_pool(jobs: Sequence[Job], opts: BatchOptions, run_id: str, on_row: OnRow) -> tuple[list[Row], str, bool]:
    """Build ``jobs`` with a pool of ``opts.workers`` child processes; returns (rows, backend, interrupted)."""
    cores = cpu_count()
    workers = max(1, opts.workers or cores // 2)
    threads = max(1, opts.threads or cores // workers)
    stop, rows, interrupted = threading.Event(), {}, False
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gear-twin-batch") as pool:
        futures = {pool.submit(_pool_job, job, opts, threads, run_id, stop): job for job in jobs}
        pending = set(futures)
        while pending:
            try:
                for fut in as_completed(pending):
                    pending.discard(fut)
                    rows[futures[fut].name] = row = _result(fut, futures[fut])
                    on_row(row)
            except KeyboardInterrupt:  # pass it on to the running builds (they remove their partial output)
                interrupted = True
                stop.set()
                _interrupt_children()
    return [rows[j.name] for j in jobs], f"local pool: {workers} worker(s) x {threads} thread(s)", interrupted


def _result(fut, job: Job) -> Row:
    try:
        return fut.result()
    except Exception as e:  # noqa: BLE001  a failure of the batch machinery itself: recorded, the batch goes on
        return failed_row(job, ERROR, f"{type(e).__name__}: {e}")


def _interrupt_children() -> None:
    """SIGINT to every build process started by this process (when Ctrl-C reached only the batch)."""
    for pid in _child_pids():
        try:
            os.kill(pid, signal.SIGINT)
        except OSError:
            pass


def _child_pids() -> list[int]:
    me, out = str(os.getpid()), []
    for task in glob.glob(f"/proc/{me}/task/*/children"):
        out += [int(p) for p in _read(task).split()]
    return out


# ---- Ray -------------------------------------------------------------------------------------------------

def _ray():
    try:
        import ray  # optional: the 'batch' extra; only --ray needs it
    except ImportError as e:
        raise InputError("--ray needs Ray, which is not installed: pip install 'gear-twin[batch]'") from e
    return ray


def ray_task(job: Job, device: str, overwrite: bool, threads: int, run_id: str) -> Row:
    """Body of the Ray task: the same child process as the pool's (LostWorker makes Ray retry it)."""
    return build_one(job, device, overwrite, threads, run_id)


def _ray_start(ray, where: str) -> Optional[str]:
    """Connect to Ray: 'local' starts an instance here (returns its temp folder), else join ``where``."""
    if ray.is_initialized():
        return None
    quiet = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    try:
        if where == "local":
            tmp = tempfile.mkdtemp(prefix="gt-ray-", dir="/tmp")  # short: Ray's socket paths must stay < 108 chars
            ray.init(address="local", num_cpus=cpu_count(), _temp_dir=tmp, **quiet)
            return tmp
        ray.init(address=where, log_to_driver=False, logging_level=logging.WARNING)
    except (ConnectionError, ValueError, RuntimeError) as e:
        raise InputError(f"--ray {where}: cannot start or join Ray ({e})") from e
    return ""


def ray_threads(ray, opts: BatchOptions) -> int:
    """Threads (= CPUs declared) per Ray task: --threads, else the cluster's CPUs shared by -j (at most
    the largest node's CPUs), else 1."""
    if opts.threads:
        return opts.threads
    if not opts.workers:
        return 1
    nodes = [n.get("Resources", {}).get("CPU", 0) for n in ray.nodes() if n.get("Alive")]
    total = ray.cluster_resources().get("CPU", 1)
    return max(1, min(int(max(nodes or [1])), int(total // opts.workers)))


def run_ray(jobs: Sequence[Job], opts: BatchOptions, run_id: str, on_row: OnRow) -> tuple[list[Row], str, bool]:
    """Build ``jobs`` as Ray tasks (at most ``opts.workers`` in flight when set); returns
    (rows, backend, interrupted). A Ray instance started here is shut down at the end."""
    ray = _ray()
    tmp = _ray_start(ray, opts.ray)
    rows, interrupted = {}, False
    try:
        threads = ray_threads(ray, opts)
        task = ray.remote(ray_task).options(num_cpus=threads, num_gpus=1 if opts.device == "cuda" else 0,
                                            max_retries=max(0, opts.retries), retry_exceptions=[LostWorker],
                                            name="gear-twin-build")
        queue, pending = list(jobs), {}
        try:
            while queue or pending:
                while queue and (not opts.workers or len(pending) < opts.workers):
                    job = queue.pop(0)
                    pending[task.remote(job, opts.device, opts.overwrite, threads, run_id)] = job
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    job = pending.pop(ref)
                    rows[job.name] = row = _ray_result(ray, ref, job, opts)
                    on_row(row)
        except KeyboardInterrupt:
            interrupted = True
            for ref, job in pending.items():
                ray.cancel(ref)  # KeyboardInterrupt in the task: its build gets SIGINT and cleans up
                rows[job.name] = failed_row(job, INTERRUPTED, "the batch was interrupted")
            ray.wait(list(pending), num_returns=len(pending), timeout=30)
            for job in queue:
                rows[job.name] = failed_row(job, NOT_RUN, "the batch was interrupted")
        cpus = ray.cluster_resources().get("CPU", 0)
    finally:
        if tmp is not None:
            ray.shutdown()
            if tmp:
                shutil.rmtree(tmp, ignore_errors=True)
    backend = f"ray {opts.ray}: {cpus:g} CPUs, {threads} per object" + (f", at most {opts.workers} at once"
                                                                       if opts.workers else "")
    return [rows[j.name] for j in jobs], backend, interrupted


def _ray_result(ray, ref, job: Job, opts: BatchOptions) -> Row:
    """The task's row; a task that failed on every attempt becomes a LOST (dead worker) or ERROR row."""
    try:
        return ray.get(ref)
    except (LostWorker, ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as e:
        return failed_row(job, LOST, f"{_last_line(e)} (no retries left)", 1 + max(0, opts.retries))
    except ray.exceptions.RayError as e:
        return failed_row(job, ERROR, _last_line(e))


def _last_line(e: BaseException) -> str:
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    return lines[-1] if lines else type(e).__name__
