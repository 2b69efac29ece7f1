"""Rendered clips for the belt-motion tests (motionstereo.synth) and their exact truth."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

#: camera overrides that make the raw frame an aligned belt image: straight down, no
#: distortion, belt along +u, principal point at the centre.
STRAIGHT_DOWN = {
    "tilt_deg": [0.0, 0.0],
    "distortion": [0.0, 0.0, 0.0, 0.0, 0.0],
    "belt_direction_deg": 0.0,
}


def render(preset: str, out_dir: Path, overrides: dict) -> Path:
    """Render ``preset`` with ``overrides`` into ``out_dir`` (kept if already complete)."""
    from motionstereo.synth import load_scene, render_clip

    scene = load_scene(preset, overrides)
    return render_clip(scene, out_dir, overwrite=False)


def read_frames_csv(out_dir: Path) -> dict[str, np.ndarray]:
    """``truth/frames.csv`` as arrays by column."""
    with open(Path(out_dir) / "truth" / "frames.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def belt_track(out_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """``(t_s, belt_mm)`` from ``truth/belt_track.csv`` (every millisecond)."""
    data = np.loadtxt(Path(out_dir) / "truth" / "belt_track.csv", delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1]


def truth_geometry(out_dir: Path, *, px_per_mm: float | None = None, margin_mm: float = 15.0):
    """The exact :class:`BeltGeometry` of a rendered clip, from ``truth/rig.json``; its ROI is
    the belt (camera centred over it) less ``margin_mm`` along each edge."""
    from motionstereo.belt.geometry import geometry_from_plane
    from motionstereo.camera.formats import load_camera

    camera = load_camera(Path(out_dir) / "camera.yaml")
    rig = json.loads((Path(out_dir) / "truth" / "rig.json").read_text())
    R = np.array(rig["cameras"]["left"]["R_cam_from_world"])
    normal = R @ np.array([0.0, 0.0, -1.0])  # belt plane normal, away from the camera
    direction = np.array(rig["belt_direction_cam"])
    g = geometry_from_plane(camera, normal, float(rig["belt_distance_mm"]), direction,
                            px_per_mm=px_per_mm)
    w, h = g.aligned_size
    v = np.arange(h, dtype=np.float64)
    y_mm = g.aligned_to_belt_mm(np.stack([np.zeros(h), v], axis=1))[:, 1]
    rows = np.flatnonzero(np.abs(y_mm) <= 0.5 * float(rig["belt_width_mm"]) - margin_mm)
    g.roi = (0, int(rows[0]), w, int(rows[-1] - rows[0] + 1))
    return g
