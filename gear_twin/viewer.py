"""The browser viewer behind `gear-twin view`: the asset (viser + yourdfpy), one slider per joint and a
button per observed state. Needs the ``viz`` extra."""
from __future__ import annotations

import functools
import os

import numpy as np

from twin.report import ExportReport


def _state_values(urdf_path: str) -> dict[str, dict[str, float]]:
    """State name -> {joint name: value} from the asset's export_report.json (empty when absent)."""
    path = os.path.join(os.path.dirname(os.path.abspath(urdf_path)), "export_report.json")
    return ExportReport.load(path).states() if os.path.isfile(path) else {}


def serve(urdf_path: str, port: int, host: str):
    """Start the viser server with the asset, joint sliders and state buttons; returns the server."""
    import viser  # optional: the viz extra
    import yourdfpy  # slow: 1-2 s import, only the viewer parses the URDF this way
    from viser.extras import ViserUrdf  # optional: the viz extra

    urdf = yourdfpy.URDF.load(urdf_path, load_meshes=True, build_scene_graph=True,
                              filename_handler=functools.partial(yourdfpy.filename_handler_relative_to_urdf_file,
                                                               urdf_fname=urdf_path))
    server = viser.ViserServer(host=host, port=port)
    vu = ViserUrdf(server, urdf_or_path=urdf)
    sliders, ranges = [], []
    names = list(vu.get_actuated_joint_limits().keys())

    def update(_=None):
        vu.update_cfg(np.array([s.value for s in sliders], dtype=np.float64))

    with server.gui.add_folder("Joints"):
        for name, (lo, hi) in vu.get_actuated_joint_limits().items():
            lo = -np.pi if lo is None else float(lo)
            hi = np.pi if hi is None else float(hi)
            s = server.gui.add_slider(name, min=lo, max=hi, step=max((hi - lo) / 500.0, 1e-5),
                                      initial_value=min(max(0.0, lo), hi))
            s.on_update(update)
            sliders.append(s)
            ranges.append((lo, hi))
    with server.gui.add_folder("Observed states"):
        for state, values in _state_values(urdf_path).items():
            button = server.gui.add_button(state)

            def go(_, values=values):
                for n, s, (lo, hi) in zip(names, sliders, ranges):
                    if n in values:
                        s.value = min(max(values[n], lo), hi)
                update()

            button.on_click(go)
    update()
    return server
