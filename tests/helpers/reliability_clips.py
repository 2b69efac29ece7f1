"""The small rendered clips the reliability tests run on, with their exact belt file."""

from __future__ import annotations

from pathlib import Path

from motionstereo.belt.geometry import save_belt
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry


def calibrated_clip(folder: Path, frames: int) -> Path:
    """``lab-sd`` with ``frames`` frames in ``folder``, and its exact ``belt.yaml`` (camera
    embedded) beside ``camera.yaml``."""
    render_clip(load_scene("lab-sd", {"frames": frames}), folder)
    save_belt(true_belt_geometry(folder), folder / "belt.yaml", embed_camera=True)
    return folder
