"""Options of the benchmark commands (light: dataclasses only, read by the CLI for its defaults)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional


@dataclass(frozen=True)
class SuiteOptions:
    """What one suite run covers and how it runs."""

    split: str = "dev"
    """'dev' (tune on it) or 'test' (report only)."""
    n: int = 12
    """Objects, spread evenly over the families."""
    families: tuple[str, ...] | None = None
    """Families to draw from (default: all)."""
    objects: tuple[str, ...] = ()
    """Existing capture folders to score instead of synthesized ones (ArtGS / PARIS format, gt/ for metrics)."""
    noise: str = "none"
    """Capture noise of the synthesized objects ('none' | 'realistic'); 'realistic' scores with the
    robustness bounds (``gear_twin.bench.score.NOISY``)."""
    preset: str = "fast"
    """Build preset (what a user gets by default)."""
    sets: tuple[str, ...] = ()
    """Extra ``--set`` flags for every build (the suite's default is none: the defaults a user gets)."""
    synth_args: tuple[str, ...] = ()
    """Extra ``gear-twin synth`` flags (e.g. ``--res 128``); default: the synth defaults."""
    jobs: int = 1
    """Objects built at once (``gear-twin batch -j``)."""
    ray: Optional[str] = None
    """Run the builds as Ray tasks ('local' | 'auto' | an address), as ``gear-twin batch --ray``."""
    overwrite: bool = False
    """Rebuild objects that already have a finished build."""
    seed: int = 0
    """``--seed`` of every build."""
