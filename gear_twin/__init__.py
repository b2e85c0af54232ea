"""gear_twin: the `gear-twin` application, on top of the three libraries.

``gear_twin.cli`` is the typer command line; ``gear_twin.config`` resolves presets and ``--set``
overrides into every stage's settings; ``gear_twin.report`` writes report.html and the settings files
of a build; ``gear_twin.staging`` writes output folders atomically; ``gear_twin.batch`` builds many captures on a
local pool or a Ray cluster; ``gear_twin.bench`` holds the
benchmarks behind ``gear-twin bench``. This is the only package that composes ``gear``
(reconstruction), ``twin`` (asset export), ``sim_checks`` (validation) and ``benchgen`` (captures).
"""
__version__ = "0.1.0"
