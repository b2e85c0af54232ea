"""`gear-twin synth` (commands register on gear.cli._app.app)."""
from gear.cli._app import app  # noqa: F401
