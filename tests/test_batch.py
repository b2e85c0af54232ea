"""`gear-twin batch`: many captures, each built as `gear-twin build` would, on the local pool or on Ray.

The machinery (inputs, names, resume, failure rows, lost-worker retries, thread limits) runs against a fake
build process (a few lines of Python standing in for ``python -m gear_twin.batch_child``); the end-to-end
tests run real tiny builds: ``--ray local`` over two captures and a broken folder, and a pool whose build
process is killed mid-run (retried, nothing left half-written).
"""
from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time

import pytest
from typer.testing import CliRunner

from _build_helpers import CUT, copy_scene, leftovers, tiny_scene
from gear.errors import InputError
from gear_twin import batch_backends
from gear_twin.batch import expand_inputs, plan_jobs, run_batch, unique_names
from gear_twin.batch_model import BUILT, CHECK_FAILED, ERROR, LOST, PASSED, UNUSABLE, BatchOptions
from gear_twin.cli import app

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

FAKE = r"""
import json, os, signal, sys
capture, out, mode = sys.argv[1], sys.argv[2], os.path.basename(sys.argv[1])
with open(os.path.join(capture, "calls"), "a") as f:
    f.write("x")
calls = os.path.getsize(os.path.join(capture, "calls"))
if mode == "killed" or (mode == "flaky" and calls == 1):
    os.kill(os.getpid(), signal.SIGKILL)
if mode == "bad":
    print("inputs       loading", capture)
    print("error: invalid scene (1 problem(s)):")
    print("  - transforms_train_end.json: missing")
    sys.exit(2)
if mode == "crash":
    print("Traceback (most recent call last):")
    print("TypeError: object of type 'float' has no len()")
    sys.exit(1)
os.makedirs(out, exist_ok=True)
status = "failed" if mode == "weak" else "passed"
json.dump({"status": status, "failures": ["physics:free drift 0.3"] if status == "failed" else [],
           "timings": {"total": 1.5}, "threads": os.environ.get("OMP_NUM_THREADS"),
           "joints": [{"part": 1, "type": "revolute"}, {"part": 2, "type": "prismatic"}]},
          open(os.path.join(out, "build.json"), "w"))
sys.exit(0 if status == "passed" else 1)
"""
"""Stand-in for one object's build process; the capture folder's name says how it behaves."""


@pytest.fixture
def fake_build(monkeypatch):
    def cmd(job, device, overwrite):
        return [sys.executable, "-c", FAKE, job.capture, job.out_dir]

    monkeypatch.setattr(batch_backends, "child_command", cmd)


def captures(root, *modes):
    out = []
    for m in modes:
        os.makedirs(root / m, exist_ok=True)
        out.append(str(root / m))
    return out


def read(path) -> str:
    with open(path, errors="replace") as f:
        return f.read()


def calls(capture) -> int:
    path = os.path.join(capture, "calls")
    return os.path.getsize(path) if os.path.exists(path) else 0


def test_inputs_folders_globs_and_list_files(tmp_path):
    caps = captures(tmp_path / "data", "a", "b", "c")
    listing = tmp_path / "list.txt"
    listing.write_text("# my captures\ndata/c\n\n" + caps[0] + "   # again: kept once\n")
    got = expand_inputs([caps[1], str(tmp_path / "data" / "[ab]"), str(listing)])
    assert got == [caps[1], caps[0], caps[2]]
    assert expand_inputs([str(tmp_path / "missing")]) == [str(tmp_path / "missing")]  # recorded as that object's failure
    with pytest.raises(InputError, match="matches no folder"):
        expand_inputs([str(tmp_path / "data" / "z*")])


def test_names_are_unique_and_readable():
    assert unique_names(["/d/cabinet/seed0", "/d/drawer/seed0", "/e/table"]) == ["cabinet_seed0", "drawer_seed0",
                                                                                  "table"]
    assert unique_names(["/x/logs", "/a/b", "/c/b"]) == ["x_logs", "a_b", "c_b"]
    assert unique_names(["/b", "/b/"]) == ["b", "b-2"]


def test_failures_are_recorded_and_the_batch_goes_on(fake_build, tmp_path):
    caps = captures(tmp_path, "ok", "weak", "bad", "crash")
    out = tmp_path / "out"
    seen = []
    summary = run_batch(plan_jobs(caps, out), BatchOptions(workers=2, threads=3, summary_dir=str(out)), seen.append)
    rows = {r.name: r for r in summary.rows}
    assert [r.name for r in summary.rows] == ["ok", "weak", "bad", "crash"] and len(seen) == 4
    assert (rows["ok"].verdict, rows["ok"].exit_code, rows["ok"].parts) == (PASSED, 0, 2)
    assert rows["ok"].joint_types == ["revolute", "prismatic"] and rows["ok"].build["threads"] == "3"
    assert rows["weak"].verdict == CHECK_FAILED and "physics:free drift" in rows["weak"].reason
    assert rows["bad"].verdict == UNUSABLE and rows["bad"].exit_code == 2
    assert rows["bad"].reason == "invalid scene (1 problem(s)): transforms_train_end.json: missing"
    assert rows["crash"].verdict == ERROR and "has no len()" in rows["crash"].reason
    for r in summary.rows:
        assert os.path.isfile(r.log) and r.attempts == 1 and r.peak_mb > 0 and r.wall_s > 0
    assert summary.exit_code == 1 and summary.counts()["built"] == 2
    data = json.loads(read(out / "batch.json"))
    assert [r["verdict"] for r in data["rows"]] == [PASSED, CHECK_FAILED, UNUSABLE, ERROR]
    assert data["rows"][0]["build"]["status"] == "passed" and data["rows"][0]["report"].endswith("ok/report.html")
    table = (out / "batch.md").read_text()
    assert all(f"| {n} |" in table for n in rows) and "local pool: 2 worker(s) x 3 thread(s)" in table


def test_resume_skips_finished_assets_unless_overwrite(fake_build, tmp_path):
    caps = captures(tmp_path, "ok", "bad")
    out = tmp_path / "out"
    first = run_batch(plan_jobs(caps, out), BatchOptions(workers=1, summary_dir=str(out)))
    again = run_batch(plan_jobs(caps, out), BatchOptions(workers=1, summary_dir=str(out)))
    assert calls(caps[0]) == 1 and calls(caps[1]) == 2  # the finished asset is skipped; the failure is retried
    ok = again.rows[0]
    assert ok.skipped and ok.verdict == PASSED and ok.wall_s == first.rows[0].wall_s  # timings kept from last run
    assert again.rows[1].verdict == UNUSABLE and not again.rows[1].skipped
    run_batch(plan_jobs(caps, out), BatchOptions(workers=1, overwrite=True))
    assert calls(caps[0]) == 2


def test_a_lost_worker_is_retried_then_recorded(fake_build, tmp_path):
    caps = captures(tmp_path, "flaky", "killed")
    out = tmp_path / "out"
    summary = run_batch(plan_jobs(caps, out), BatchOptions(workers=2, retries=2))
    flaky, killed = summary.rows
    assert flaky.verdict == PASSED and flaky.attempts == 2
    assert killed.verdict == LOST and calls(caps[1]) == 3 and "SIGKILL" in killed.reason
    assert read(flaky.log).count("=== gear-twin batch") == 2  # one log, both attempts


def test_cli_rejects_bad_flags_before_any_build(fake_build, tmp_path):
    caps = captures(tmp_path, "ok")
    res = CliRunner().invoke(app, ["batch", *caps, "-o", str(tmp_path / "out"), "--set", "em.no_such_field=1"])
    assert res.exit_code == 2 and res.output.count("error:") == 1, res.output
    assert calls(caps[0]) == 0 and not os.path.exists(tmp_path / "out")


def test_ray_missing_says_how_to_install(fake_build, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(InputError, match=r"pip install 'gear-twin\[batch\]'"):
        run_batch(plan_jobs(captures(tmp_path, "ok"), tmp_path / "out"), BatchOptions(ray="local"))


# ---- real tiny builds ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def doors(tmp_path_factory):
    """Two tiny captures (copies of one cabinet door) and a folder whose capture is broken."""
    src, root = tiny_scene(tmp_path_factory), tmp_path_factory.mktemp("batch_caps")
    a, b, broken = (copy_scene(src, root / n) for n in ("door_a", "door_b", "broken"))
    (broken / "transforms_train_start.json").write_text('{"frames": [')
    return str(a), str(b), str(broken)


def batch_cli(out, *args):
    return CliRunner().invoke(app, ["batch", *map(str, args), "-o", str(out), "--preset", "fast", "--seed", "3", *CUT])


def check_doors(out, res, names=("door_a", "door_b")):
    data = json.loads(read(out / "batch.json"))
    rows = {r["name"]: r for r in data["rows"]}
    for n in names:
        assert rows[n]["verdict"] in BUILT, (rows[n], res.output)
        assert os.path.isfile(out / n / "asset.urdf") and rows[n]["build"]["joints"], n
    assert leftovers(str(out)) == []
    return data, rows


def test_ray_local_two_captures_and_a_broken_folder(doors, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "out"
    res = batch_cli(out, *doors, "--ray", "local")
    assert res.exit_code == 1, res.output  # the broken capture failed
    data, rows = check_doors(out, res)
    assert rows["broken"]["verdict"] == UNUSABLE and rows["broken"]["exit_code"] == 2
    assert "corrupt json" in rows["broken"]["reason"] and os.path.isfile(rows["broken"]["log"])
    assert not os.path.exists(out / "broken")
    assert data["backend"].startswith("ray local") and data["counts"]["built"] == 2 and data["counts"]["failed"] == 1
    table = (out / "batch.md").read_text()
    assert all(f"| {n} |" in table for n in ("door_a", "door_b", "broken"))


def _child_of(out, name: str):
    """pid and parent pid of the build process writing OUT/NAME, once its staging folder exists."""
    target = f"{out}/{name}/asset.urdf"
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = read(f"/proc/{pid}/cmdline").split("\0")
            ppid = int(read(f"/proc/{pid}/stat").rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        staging = any(f.startswith(f".{name}.partial-") for f in leftovers(str(out)))
        if "gear_twin.batch_child" in cmd and target in cmd and staging:
            return int(pid), ppid
    return None


def kill_mid_run(out, name: str, which: str, killed: list, timeout: float = 240.0) -> threading.Thread:
    """A thread that SIGKILLs the build of OUT/NAME once it is mid-run (which='child': the build process;
    'parent': the worker that started it), and records what it killed."""
    def watch():
        t0 = time.time()
        while time.time() - t0 < timeout and not killed:
            found = _child_of(out, name)
            if found:
                pid = found[0] if which == "child" else found[1]
                killed.append((pid, read(f"/proc/{pid}/cmdline").replace("\0", " ")))
                os.kill(pid, signal.SIGKILL)
            time.sleep(0.3)

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    return th


def test_a_killed_build_process_is_retried(doors, tmp_path):
    out, killed = tmp_path / "out", []
    watcher = kill_mid_run(out, "door_a", "child", killed)
    res = batch_cli(out, doors[0], doors[2], "-j", "2")
    watcher.join(1)
    assert killed, "the build of door_a was never seen mid-run"
    data, rows = check_doors(out, res, names=("door_a",))
    assert rows["door_a"]["attempts"] == 2 and "attempt 2" in read(rows["door_a"]["log"])
    assert rows["broken"]["verdict"] == UNUSABLE and rows["broken"]["attempts"] == 1
    assert all(r["verdict"] in BUILT or r["reason"] for r in data["rows"])  # built or recorded, nothing lost


@pytest.mark.slow
def test_a_killed_ray_worker_is_retried(doors, tmp_path):
    pytest.importorskip("ray")
    out, killed = tmp_path / "out", []
    watcher = kill_mid_run(out, "door_a", "parent", killed)
    res = batch_cli(out, doors[0], doors[1], "--ray", "local")
    watcher.join(1)
    assert killed and killed[0][1].startswith("ray::"), killed  # the Ray worker itself died
    data, rows = check_doors(out, res)
    assert rows["door_a"]["attempts"] == 2
