"""Logging of the application: what reaches the terminal, and the log file of a long command.

The terminal shows each command's own progress (printed by the command) and, from the libraries,
warnings and errors; ``-v`` adds every log record down to DEBUG, ``-q`` keeps errors only. A command
that writes an output folder also writes a log file there with every record at DEBUG (``log_file``):
that is where the details go (which CoACD fallback, each axis-snap decision), beside result.json.
Python warnings (``warnings.warn``) are routed into logging, so a library warning lands in the log
file, and on the terminal only with ``-v``.
"""
from __future__ import annotations

import contextlib
import logging

FORMAT = "%(levelname)s %(name)s: %(message)s"
FILE_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
QUIET_LIBS = ("OpenGL", "trimesh", "matplotlib", "PIL", "numba", "py.warnings")
"""Third-party loggers (and Python warnings) kept off the terminal unless ``-v``."""
CHATTY_LIBS = ("PIL", "matplotlib", "numba", "OpenGL")
"""Third-party loggers whose DEBUG records (PNG chunk dumps and the like) stay out of the log file too."""


class _Terminal(logging.StreamHandler):
    """The stderr handler installed by ``configure``."""


def terminal_level(verbose: bool = False, quiet: bool = False) -> int:
    """DEBUG with -v, ERROR with -q, else WARNING (the command prints its own progress)."""
    return logging.DEBUG if verbose else logging.ERROR if quiet else logging.WARNING


def configure(verbose: bool = False, quiet: bool = False) -> None:
    """(Re)install the terminal handler at the level the flags ask for. Called by the app callback
    (``gear-twin -v CMD``) and again by each command (``gear-twin CMD -v``): the later call wins."""
    root = logging.getLogger()
    for h in [h for h in root.handlers if isinstance(h, _Terminal)]:
        root.removeHandler(h)
    handler = _Terminal()
    handler.setFormatter(logging.Formatter(FORMAT))
    level = terminal_level(verbose, quiet)
    handler.setLevel(level)
    if not verbose:
        handler.addFilter(lambda r: not r.name.startswith(QUIET_LIBS) or r.levelno >= logging.ERROR)
    root.addHandler(handler)
    root.setLevel(min(level, _file_level(root)))
    logging.captureWarnings(True)


def _file_level(root: logging.Logger) -> int:
    files = [h.level for h in root.handlers if isinstance(h, logging.FileHandler)]
    return min(files) if files else logging.CRITICAL


@contextlib.contextmanager
def log_file(path: str):
    """Every log record (DEBUG and up) also goes to ``path`` while the block runs."""
    root = logging.getLogger()
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setLevel(logging.DEBUG)
    handler.setFormatter(logging.Formatter(FILE_FORMAT))
    handler.addFilter(lambda r: r.levelno >= logging.INFO or not r.name.startswith(CHATTY_LIBS))
    old = root.level
    root.addHandler(handler)
    root.setLevel(logging.DEBUG)
    try:
        yield path
    finally:
        root.removeHandler(handler)
        handler.close()
        root.setLevel(old)
