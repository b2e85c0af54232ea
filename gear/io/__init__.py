"""Loading and saving captures and results (a leaf package: imports nothing from gear's stages)."""
from gear.io.gt import GroundTruth, GTJoint, load_gt, save_gt
from gear.io.loader import detect_format, load_scene
from gear.io.paris import load_paris
from gear.io.save import save_scene
from gear.io.types import STATE_NAMES, Camera, Scene, StateData, Views, opencv_to_opengl, opengl_to_opencv
from gear.io.validate import SceneError

__all__ = ["STATE_NAMES", "Camera", "Scene", "StateData", "Views", "opencv_to_opengl", "opengl_to_opencv",
           "load_scene", "load_paris", "detect_format", "save_scene", "SceneError",
           "GroundTruth", "GTJoint", "load_gt", "save_gt"]
