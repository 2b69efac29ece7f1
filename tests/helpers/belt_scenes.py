"""Synthetic belt scenes from projected board corners (no rendering): shared test helpers."""

from __future__ import annotations

import numpy as np

from motionstereo.camera.calibrate import BoardSpec, BoardView
from motionstereo.camera.model import CameraModel


def rot(axis: str, deg: float) -> np.ndarray:
    """Rotation matrix about a coordinate axis."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def make_camera(model: str = "pinhole", size: tuple[int, int] = (1280, 800)) -> CameraModel:
    """A distorted camera of either lens model."""
    w, h = size
    K = np.array([[900.0, 0, w / 2 - 3.5], [0, 902.0, h / 2 + 2.25], [0, 0, 1]])
    d = (
        [-0.28, 0.09, 0.0006, -0.0004, -0.012]
        if model == "pinhole"
        else [0.05, -0.02, 0.01, -0.003]
    )
    return CameraModel(K, np.array(d), size, model)  # type: ignore[arg-type]


def belt_scene(
    *, tilt_deg: float = 10.0, yaw_deg: float = 30.0, distance_mm: float = 600.0
) -> tuple[np.ndarray, np.ndarray, float]:
    """Camera pose over a belt.

    Returns:
        ``(R_cam_from_world, t_cam_from_world, distance)`` with world = belt frame (x travel,
        z up); the camera looks down, tilted by ``tilt_deg`` about its x axis and with travel
        at ``yaw_deg`` to the image rows.
    """
    # camera looking straight down: camera Z = -world z, camera X = world x, camera Y = -world y
    R0 = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])
    R = rot("x", tilt_deg) @ rot("z", yaw_deg) @ R0
    centre = np.array([0.0, 0.0, distance_mm])
    t = -R @ centre
    return R, t, distance_mm


def board_views(
    camera: CameraModel,
    board: BoardSpec,
    R: np.ndarray,
    t: np.ndarray,
    *,
    travel_mm: np.ndarray,
    start_xy_mm: tuple[float, float] = (-150.0, -60.0),
    board_yaw_deg: float = 7.0,
    noise_px: float = 0.0,
    seed: int = 0,
) -> list[BoardView]:
    """Views of ``board`` lying on the belt, moved by ``travel_mm`` along world x."""
    rng = np.random.default_rng(seed)
    obj = board.object_points()
    Rb = rot("z", board_yaw_deg)
    views = []
    for i, s in enumerate(travel_mm):
        pw = obj @ Rb.T + np.array([start_xy_mm[0] + s, start_xy_mm[1], 0.0])
        pc = pw @ R.T + t
        uv = camera.project(pc)
        if not np.all(np.isfinite(uv)):
            continue
        w, h = camera.image_size
        if (
            uv[:, 0].min() < 0
            or uv[:, 1].min() < 0
            or uv[:, 0].max() > w - 1
            or uv[:, 1].max() > h - 1
        ):
            continue
        uv = uv + rng.normal(0, noise_px, uv.shape)
        views.append(BoardView(f"frame {i}", uv, obj.copy(), np.arange(len(obj)), 100.0))
    return views
