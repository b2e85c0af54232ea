"""`gear-twin view ASSET.urdf`: an interactive viewer (viser, in the browser) with one slider per joint
and buttons for the observed states. Needs the ``viz`` extra: ``pip install 'gear-twin[viz]'``."""
from __future__ import annotations

import typer

from gear_twin.cli.app import app

INSTALL_HINT = "the viewer needs viser: pip install 'gear-twin[viz]'  (or: pip install viser)"


def _state_values(urdf_path: str) -> dict[str, dict[str, float]]:
    """State name -> {joint name: value} from the asset's export_report.json (empty when absent)."""
    import json
    import os

    path = os.path.join(os.path.dirname(os.path.abspath(urdf_path)), "export_report.json")
    if not os.path.isfile(path):
        return {}
    with open(path) as f:
        joints = json.load(f).get("joints", {})
    states: dict[str, dict[str, float]] = {}
    for name, j in joints.items():
        for s, v in j.get("state_values", {}).items():
            states.setdefault(s, {})[name] = float(v)
    return states


def serve(urdf_path: str, port: int, host: str):
    """Start the viser server with the asset, joint sliders and state buttons; returns the server."""
    import functools

    import numpy as np
    import viser
    import yourdfpy
    from viser.extras import ViserUrdf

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


@app.command()
def view(
    asset: str = typer.Argument(..., help="The asset's URDF (or its folder)."),
    port: int = typer.Option(8080, "--port", help="Port of the viewer (open http://HOST:PORT)."),
    host: str = typer.Option("0.0.0.0", "--host", help="Interface to listen on."),
) -> None:
    """Show an asset in the browser with one slider per joint (needs the `viz` extra)."""
    import os
    import time

    from rich.console import Console

    console = Console(stderr=True)
    path = os.path.join(asset, "asset.urdf") if os.path.isdir(asset) else asset
    if not os.path.isfile(path) or not path.endswith(".urdf"):
        console.print(f"[red]error:[/red] no URDF at {asset!r}", highlight=False)
        raise typer.Exit(2)
    try:
        import viser  # noqa: F401
    except ImportError:
        console.print(f"error: {INSTALL_HINT}", style="red", markup=False, highlight=False)
        raise typer.Exit(2)
    serve(path, port, host)
    console.print(f"viewer on http://{host}:{port} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
