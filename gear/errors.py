"""Errors a user can act on. The CLI maps every ``InputError`` to one clear message and exit code 2."""


class InputError(ValueError):
    """The input (capture, flags, output location) cannot produce a twin; the message says why."""


class NoMotionError(InputError):
    """The two states show no part that moves."""


class NumPartsError(InputError):
    """``--num-parts`` asks for more movable parts than the capture shows."""
