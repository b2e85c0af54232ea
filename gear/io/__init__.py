"""Loading and saving captures and results (a leaf package: imports nothing from gear's stages)."""
from gear.io.types import STATE_NAMES, Camera, Scene, StateData, Views, opencv_to_opengl, opengl_to_opencv

__all__ = ["STATE_NAMES", "Camera", "Scene", "StateData", "Views", "opencv_to_opengl", "opengl_to_opencv"]
