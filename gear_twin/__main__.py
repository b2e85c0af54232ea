"""``python -m gear_twin ...`` is ``gear-twin ...`` (used where the console script may not be on PATH)."""
from gear_twin.cli import app

app()
