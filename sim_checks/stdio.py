"""``capture_fds``: the text a simulator prints from C straight to file descriptors 1/2 (MuJoCo's runtime
warnings, PyBullet's loader output and build banner), captured so it becomes report messages instead of
noise on the terminal."""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile


class Captured:
    """What a ``capture_fds`` block printed (``text`` is filled when the block exits)."""

    text = ""


@contextlib.contextmanager
def capture_fds():
    """Redirect the process's stdout/stderr file descriptors (C and Python) into a temp file; the text is
    in the yielded object's ``.text`` after the block."""
    res = Captured()
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as f:
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
        try:
            yield res
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            f.seek(0)
            res.text = f.read().decode(errors="replace")
