"""One build of a batch: ``python -m gear_twin.batch_child build CAPTURE -o OUT/asset.urdf ...``.

It runs the ``gear-twin`` command line itself (same staging, same exit codes as ``gear-twin build``),
after asking the kernel to kill it when the process that launched it dies (Linux parent-death signal):
a lost pool or Ray worker never leaves an orphan build writing into OUT/ while its retry runs.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys

from gear_twin.cli import app

PARENT_ENV = "GEAR_TWIN_BATCH_PARENT"
"""Environment variable holding the launcher's pid (to notice a launcher that died before prctl)."""
PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """SIGKILL this process when its launcher dies; exit at once when it already has."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: no parent-death signal; the build still runs
        return
    parent = os.environ.get(PARENT_ENV)
    if parent and os.getppid() != int(parent):
        os._exit(137)


def main(argv: list[str]) -> None:
    die_with_parent()
    app(argv, prog_name="gear-twin")


if __name__ == "__main__":
    main(sys.argv[1:])
