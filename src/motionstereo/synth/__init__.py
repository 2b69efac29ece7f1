"""Synthetic conveyor renderer with exact ground truth (the project's measuring instrument).

Typical use::

    from motionstereo.synth import load_scene, render_clip, Renderer
    scene = load_scene("lab-sd", {"frames": 8})
    render_clip(scene, "out/lab-sd")          # files + truth, see motionstereo.synth.clip
    image, truth = Renderer(scene).render(0.0)  # in memory
"""

from motionstereo.synth.clip import Capture, plan_captures, render_clip
from motionstereo.synth.renderer import (
    CameraPose,
    FrameTruth,
    Renderer,
    camera_model_from_scene,
    camera_pose_from_scene,
)
from motionstereo.synth.scene import PRESET_NAMES, BeltProfile, load_scene

__all__ = [
    "PRESET_NAMES",
    "BeltProfile",
    "CameraPose",
    "Capture",
    "FrameTruth",
    "Renderer",
    "camera_model_from_scene",
    "camera_pose_from_scene",
    "load_scene",
    "plan_captures",
    "render_clip",
]
