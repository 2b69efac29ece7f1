"""Scoring a belt geometry against the renderer's ground truth (``truth/rig.json``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.geometry import BeltGeometry


def score_against_truth(
    geo: BeltGeometry, rig_json: str | Path, *, travel_mm: float = 300.0
) -> dict:
    """Drift, scale and distance errors of ``geo`` against the true camera pose.

    Belt-fixed points on a grid spanning the aligned image are projected with the true pose
    into the raw image at belt positions ``-travel/2 .. travel/2``, mapped to the aligned image
    with ``geo``, and scored:

    * ``drift_px``: the largest change of a point's row over its track (rows epipolar);
    * ``scale_rel_err``: relative error of the measured px per mm of travel vs ``px_per_mm``;
    * ``zb_err_mm``: ``belt_distance_mm`` minus the truth.
    """
    truth = json.loads(Path(rig_json).read_text())
    cam = truth["cameras"]["left"]
    R = np.asarray(cam["R_cam_from_world"], dtype=np.float64)
    t = np.asarray(cam["t_cam_from_world_mm"], dtype=np.float64)
    aligner = FrameAligner(geo)
    # world points whose aligned positions span the full aligned width and the ROI rows
    _, y, _, h = geo.roi
    uu, vv = np.meshgrid(np.linspace(0, geo.aligned_width - 1, 15), np.linspace(y, y + h - 1, 7))
    uv0 = np.stack([uu.ravel(), vv.ravel()], 1)
    pc = geo.belt_point_to_camera(uv0)  # on the estimated plane: close to the true one
    pw = (pc - t) @ R  # world coordinates
    pw[:, 2] = 0.0  # put them exactly on the true belt plane
    steps = np.linspace(-travel_mm / 2, travel_mm / 2, 11)
    tracks = []
    for s in steps:
        raw = (pw + [s, 0.0, 0.0]) @ R.T + t
        uv_raw = geo.camera.project(raw)
        wr, hr = geo.camera.image_size
        inside = (
            (uv_raw[:, 0] >= 0)
            & (uv_raw[:, 0] <= wr - 1)
            & (uv_raw[:, 1] >= 0)
            & (uv_raw[:, 1] <= hr - 1)
        )
        al = aligner.raw_to_aligned(uv_raw)
        al[~inside] = np.nan
        tracks.append(al)
    tr = np.stack(tracks)  # (S, N, 2)
    ok = np.all(np.isfinite(tr), axis=2)
    drift, scales = [], []
    for j in range(tr.shape[1]):
        p = tr[ok[:, j], j]
        if len(p) < 2:
            continue
        drift.append(np.ptp(p[:, 1]))
        s = steps[ok[:, j]]
        scales.append(np.polyfit(s, p[:, 0], 1)[0])
    scale = float(np.median(scales))
    return {
        "drift_px": float(np.max(drift)),
        "u_span_px": float(np.nanmax(tr[..., 0]) - np.nanmin(tr[..., 0])),
        "scale_rel_err": scale / geo.px_per_mm - 1.0,
        "zb_err_mm": geo.belt_distance_mm - float(truth["belt_distance_mm"]),
        # the renderer's scale at the belt, Z_b / f: the default px_per_mm is f / Z_b
        "px_per_mm_rel_err": geo.px_per_mm * float(truth["ground_sample_mm_per_px_at_belt"]) - 1,
        "direction_err_deg": float(
            np.degrees(np.arccos(np.clip(geo.belt_direction @ truth["belt_direction_cam"], -1, 1)))
        ),
    }
