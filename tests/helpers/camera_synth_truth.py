"""Scoring a calibration against the renderer's ground truth (board poses, camera pose)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from motionstereo.camera.calibrate import CalibrationResult, project_board
from motionstereo.camera.model import CameraModel


def truth_projected_error_px(res: CalibrationResult, truth: CameraModel, clip_dir: Path) -> float:
    """Largest distance between the true image of each board corner and its projection with the
    estimated intrinsics and the estimated pose of that view, over every used view (px)."""
    objects = json.loads((clip_dir / "truth" / "objects" / "objects.json").read_text())
    rig = json.loads((clip_dir / "truth" / "rig.json").read_text())["cameras"]["left"]
    Rcw = np.asarray(rig["R_cam_from_world"], dtype=np.float64)
    tcw = np.asarray(rig["t_cam_from_world_mm"], dtype=np.float64)
    board = objects["boards"][0]
    corners = np.asarray(board["corners_board_mm"], dtype=np.float64)
    corners = np.concatenate([corners, np.zeros((len(corners), 1))], axis=1)
    poses = {p["frame"]: p for p in board["poses"]}
    worst = 0.0
    for view, rvec, tvec in zip(res.views, res.rvecs, res.tvecs, strict=True):
        pose = poses[int(view.name.split()[-1])]
        Rwb = np.asarray(pose["R_world_from_board"], dtype=np.float64)
        twb = np.asarray(pose["t_world_mm"], dtype=np.float64)
        true_uv = truth.project((corners @ Rwb.T + twb) @ Rcw.T + tcw)
        est_uv = project_board(res.camera, view.object_points, rvec, tvec)
        # the detector's corner order is the truth's or its reverse
        d = min(
            np.linalg.norm(est_uv - true_uv, axis=1).max(),
            np.linalg.norm(est_uv[::-1] - true_uv, axis=1).max(),
        )
        worst = max(worst, float(d))
    return worst
