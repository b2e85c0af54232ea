"""The CoACD child process of ``twin.collision.run_coacd_limited``:
``python -m twin.coacd_worker IN.npz OUT.npz PARAMS.json`` reads a mesh, runs CoACD with the given keyword
arguments and writes the hulls (``count``, ``v{i}``, ``f{i}``). It imports only numpy and CoACD, so the
time limit is spent decomposing, not importing. Exit 3: CoACD is not installed.
"""
from __future__ import annotations

import json
import sys

import numpy as np


def main(src: str, dst: str, prm: str) -> int:
    """Read the mesh, run CoACD, write the hulls; the exit status."""
    try:
        import coacd  # optional: CoACD may be missing; run_coacd_limited then falls back to the convex hull
    except ImportError:
        print("coacd is not installed: pip install coacd", file=sys.stderr)
        return 3
    coacd.set_log_level("error")
    data = np.load(src)
    with open(prm) as f:
        params = json.load(f)
    parts = coacd.run_coacd(coacd.Mesh(data["vertices"], data["faces"]), **params)
    out = {"count": np.array(len(parts))}
    for i, (v, f) in enumerate(parts):
        out[f"v{i}"], out[f"f{i}"] = np.asarray(v, np.float64), np.asarray(f, np.int64)
    np.savez(dst, **out)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:4]))
