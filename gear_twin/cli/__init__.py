"""The `gear-twin` command line. Each command lives in its own module and registers itself on
``app``; heavy imports happen inside the command functions. This package is the only place that
composes gear, twin and sim_checks."""
from gear_twin.cli.app import app
from gear_twin.cli import synth, evaluate, reconstruct, export, check, build, batch, bench, view  # noqa: F401,E402  (register commands)

__all__ = ["app"]
