"""The benchmark split of the random object families (``benchgen.families``).

- ``DEV_SEEDS`` = 0 .. 9 999: tune on these.
- ``TEST_SEEDS`` = 100 000 .. 109 999: report on these; never look at them while tuning.

The ranges are disjoint, so no test object is ever a dev object. ``split_objects(split, n)`` lists ``n``
objects as (family, seed): families in turn (round robin over ``families.NAMES`` or the given ones),
each family taking its split's seeds in order, so a longer list starts with the shorter one.
"""
from __future__ import annotations

from benchgen.families import NAMES

DEV_SEEDS = range(0, 10_000)
"""Seeds of the dev split (tuning)."""
TEST_SEEDS = range(100_000, 110_000)
"""Seeds of the test split (reporting only)."""
SPLITS = {"dev": DEV_SEEDS, "test": TEST_SEEDS}
"""Split name -> its seeds."""


def split_objects(split: str, n: int, families: list[str] | tuple[str, ...] | None = None) -> list[tuple[str, int]]:
    """``n`` (family, seed) pairs of ``split`` ('dev' | 'test'), spread evenly over ``families`` (default
    all, in ``families.NAMES`` order): object k is family k mod F with that family's (k div F)-th seed."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {sorted(SPLITS)}")
    fams = tuple(NAMES if families is None else families)
    unknown = [f for f in fams if f not in NAMES]
    if unknown or not fams or len(set(fams)) != len(fams):
        raise ValueError(f"families must be distinct names from {NAMES}, got {list(fams)}")
    seeds = SPLITS[split]
    if not 0 <= n <= len(fams) * len(seeds):
        raise ValueError(f"n must be in [0, {len(fams) * len(seeds)}], got {n}")
    return [(fams[k % len(fams)], seeds[k // len(fams)]) for k in range(n)]
