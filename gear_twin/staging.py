"""Write a whole output folder or nothing: work in a hidden temp folder beside the target and move it
into place at the end, so an error or Ctrl-C never leaves a half-written asset and never touches an
existing one unless ``overwrite`` is set."""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile

from gear.errors import InputError


def check_writable(final_dir: str, overwrite: bool) -> str:
    """Validate the output location before any work; returns the absolute final folder."""
    final_dir = os.path.abspath(final_dir)
    if os.path.exists(final_dir) and not os.path.isdir(final_dir):
        raise InputError(f"output {final_dir!r} exists and is not a folder")
    if os.path.isdir(final_dir) and os.listdir(final_dir) and not overwrite:
        raise InputError(f"output folder {final_dir!r} is not empty; pass --overwrite to replace it")
    parent = os.path.dirname(final_dir)
    probe = parent
    while not os.path.exists(probe):  # the nearest existing ancestor must be writable
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise InputError(f"cannot write to {parent!r}: {probe!r} is not a folder")
    try:  # a real write: permission bits alone say nothing for root or read-only mounts
        os.rmdir(tempfile.mkdtemp(prefix=".gear-twin-probe-", dir=probe))
    except OSError as e:
        raise InputError(f"cannot write to {parent!r} ({e.strerror} on {probe!r})") from e
    return final_dir


@contextlib.contextmanager
def staged_dir(final_dir: str, overwrite: bool = False):
    """Yield a temp folder; on normal exit it replaces ``final_dir``; on any exception (including
    KeyboardInterrupt) it is deleted and ``final_dir`` is left as it was."""
    final_dir = check_writable(final_dir, overwrite)
    parent = os.path.dirname(final_dir)
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=f".{os.path.basename(final_dir)}.partial-", dir=parent)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if os.path.exists(final_dir):
        old = tempfile.mkdtemp(prefix=f".{os.path.basename(final_dir)}.old-", dir=parent)
        os.rmdir(old)
        os.rename(final_dir, old)
    os.rename(tmp, final_dir)
    if old:
        shutil.rmtree(old, ignore_errors=True)
