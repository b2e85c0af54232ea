"""twin: sim-ready assets (URDF, MJCF) from one articulated model."""
