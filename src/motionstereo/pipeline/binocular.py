"""Binocular mode: a calibrated, rectified rig through the same matcher and reprojection.

Each synchronised pair of frames is rectified (rows epipolar, disparity positive), matched
with the same :class:`~motionstereo.stereo.matcher.DenseMatcher`, reprojected with the rig's
rectified focal length and baseline, and expressed in the belt frame of the left camera's
:class:`~motionstereo.belt.geometry.BeltGeometry` so that monocular and binocular results
compare point by point.

Unsynchronised cameras: when the right camera exposes ``time_offset_s`` after the left one,
the belt (and everything on it) has moved ``m = v * time_offset_s`` along the travel
direction in between. With ``X_r = R X_l + T`` this is exactly a rig with
``T' = T + R m``: the pair is rectified with the effective extrinsics, which is exact for
every depth as long as the speed over the offset is constant.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.reconstruct.reproject import Reconstruction


def rectified_rig(left: Any, right: Any, R: np.ndarray, T: np.ndarray, *, alpha: float = 0.0,
                  extra: dict | None = None) -> Any:
    """A :class:`~motionstereo.camera.rig.StereoRig` from intrinsics and extrinsics.

    Args:
        left, right: :class:`~motionstereo.camera.model.CameraModel` (same image size).
        R: ``(3, 3)`` right-from-left rotation.
        T: ``(3,)`` right-from-left translation, mm (``X_r = R X_l + T``).
        alpha: free scaling of the rectified view (0: valid pixels only).
        extra: kept in ``rig.extra``.
    """
    from motionstereo.camera.rig import StereoRig

    size = tuple(left.image_size)
    if tuple(right.image_size) != size:
        raise InputError(f"left {left.image_size} and right {right.image_size} sizes differ")
    R = np.asarray(R, float)
    T = np.asarray(T, float).reshape(3, 1)
    if left.model == "fisheye":
        R1, R2, P1, P2, Q = cv2.fisheye.stereoRectify(
            left.camera_matrix, left.dist_coeffs.reshape(4, 1), right.camera_matrix,
            right.dist_coeffs.reshape(4, 1), size, R, T, cv2.CALIB_ZERO_DISPARITY,
            newImageSize=size, balance=alpha)
    else:
        R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
            left.camera_matrix, left.dist_coeffs, right.camera_matrix, right.dist_coeffs, size,
            R, T, flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)
    if abs(P2[1, 3]) > abs(P2[0, 3]):
        raise InputError("the cameras are stacked vertically; the baseline must run along rows")
    return StereoRig(left=left, right=right, R=R, T=T.ravel(), R1=np.asarray(R1, float),
                     R2=np.asarray(R2, float), P1=np.asarray(P1, float),
                     P2=np.asarray(P2, float), Q=np.asarray(Q, float), rectified_size=size,
                     extra=dict(extra or {}))


def compensate_time_offset(rig: Any, belt_direction_cam: np.ndarray, speed_mm_s: float,
                           time_offset_s: float) -> Any:
    """The rig as seen by the scene when the right camera lags by ``time_offset_s``."""
    if time_offset_s == 0 or speed_mm_s == 0:
        return rig
    m = float(speed_mm_s) * float(time_offset_s) * np.asarray(belt_direction_cam, float)
    T_eff = rig.T + rig.R @ m
    return rectified_rig(rig.left, rig.right, rig.R, T_eff,
                         extra={"time_offset_s": time_offset_s, "T_effective_mm": T_eff.tolist()})


@dataclass
class BinocularResult:
    """One reconstructed binocular pair (arrays on the rectified left grid)."""

    index: int
    frame: int
    disparity_px: np.ndarray
    confidence: np.ndarray
    validity: np.ndarray
    reconstruction: Reconstruction
    colour_bgr: np.ndarray
    timings_s: dict[str, float]


class BinocularPipeline:
    """Rectify, match and reproject synchronised left/right frames.

    Args:
        rig: the calibrated :class:`~motionstereo.camera.rig.StereoRig`.
        belt: the left camera's belt geometry (for heights and the belt frame).
        preset: matcher preset.
        min_height_mm, max_height_mm: heights searched.
    """

    def __init__(self, rig: Any, belt: Any, *, preset: str = "default",
                 min_height_mm: float = -15.0, max_height_mm: float = 200.0) -> None:
        from motionstereo.stereo.matcher import DenseMatcher

        if tuple(rig.left.image_size) != tuple(belt.camera.image_size):
            raise InputError("the rig's left camera and the belt geometry differ in size")
        self.rig = rig
        self.belt = belt
        self.matcher = DenseMatcher(preset)
        self.min_height_mm = min_height_mm
        self.max_height_mm = max_height_mm
        self._maps = rig.rectify_maps()
        # rectified left frame -> virtual belt camera frame
        self._R_virtual_from_rect = belt.rotation @ rig.R1.T
        self._range = self._disparity_range()

    def _disparity_range(self) -> tuple[int, int]:
        """Disparities of the belt plane and of the top of the height range in view."""
        w, h = self.rig.rectified_size
        f = self.rig.focal_px
        B = self.rig.baseline_mm
        cx_off = float(self.rig.P1[0, 2] - self.rig.P2[0, 2])
        K = self.rig.P1[:, :3]
        uu, vv = np.meshgrid(np.linspace(0, w - 1, 9), np.linspace(0, h - 1, 9))
        rays = np.linalg.solve(K, np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)]))
        n_rect = self.rig.R1 @ self.belt.belt_normal
        along = n_rect @ rays  # depth-per-unit-Z along the normal
        ok = along > 1e-6
        if not np.any(ok):
            raise InputError("the rectified left camera does not see the belt")
        d = []
        for height in (self.min_height_mm, self.max_height_mm):
            z = (self.belt.belt_distance_mm - height) / along[ok]
            d.append(f * B / z + cx_off)
        lo = math.floor(min(d[0].min(), d[1].min())) - 2
        hi = math.ceil(max(d[0].max(), d[1].max())) + 2
        return lo, hi - lo

    def match_frames(self, index: int, frame: int, left: np.ndarray,
                     right: np.ndarray) -> BinocularResult:
        """Rectify, match and reproject one synchronised pair."""
        t0 = time.perf_counter()
        (lx, ly), (rx, ry) = self._maps
        rl = cv2.remap(left, lx, ly, cv2.INTER_LINEAR)
        rr = cv2.remap(right, rx, ry, cv2.INTER_LINEAR)
        t1 = time.perf_counter()
        min_d, num_d = self._range
        res = self.matcher.match(rl, rr, min_disparity=min_d, num_disparities=num_d)
        t2 = time.perf_counter()
        disparity = res.disparity_px.astype(np.float64)
        depth_rect = self.rig.depth_from_disparity(disparity)
        h, w = disparity.shape
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
        K = self.rig.P1
        X = (uu - K[0, 2]) * depth_rect / K[0, 0]
        Y = (vv - K[1, 2]) * depth_rect / K[1, 1]
        P_rect = np.stack([X, Y, depth_rect], axis=-1)
        P_v = P_rect @ self._R_virtual_from_rect.T
        height = self.belt.belt_distance_mm - P_v[..., 2]
        xyz = np.stack([P_v[..., 0], -P_v[..., 1], height], axis=-1)
        depth_cam = P_rect @ self.rig.R1[:, 2]  # left camera Z (R1^T P, third row)
        rec = Reconstruction(height.astype(np.float32), depth_cam.astype(np.float32),
                             xyz.astype(np.float32))
        t3 = time.perf_counter()
        return BinocularResult(index, frame, disparity.astype(np.float32),
                               res.confidence.astype(np.float32), res.validity, rec, rl,
                               {"rectify": t1 - t0, "match": t2 - t1, "reproject": t3 - t2})

    def run(self, left_frames: Iterable[tuple[float, np.ndarray]],
            right_frames: Iterable[tuple[float, np.ndarray]], *, stride: int = 1,
            max_pairs: int | None = None) -> Iterator[BinocularResult]:
        """Match frame ``i`` of the left stream with frame ``i`` of the right stream."""
        emitted = 0
        for i, ((_tl, fl), (_tr, fr)) in enumerate(zip(left_frames, right_frames, strict=False)):
            if i % stride:
                continue
            yield self.match_frames(emitted, i, fl, fr)
            emitted += 1
            if max_pairs is not None and emitted >= max_pairs:
                return


def true_rig(folder: Any) -> Any:
    """The exact rig of a rendered binocular clip (from ``truth/rig.json``)."""
    from pathlib import Path

    from motionstereo.camera.formats import load_camera
    from motionstereo.synth.truth import load_truth

    folder = Path(folder)
    truth = load_truth(folder)
    if "stereo" not in truth.rig:
        raise InputError("not a binocular clip (no stereo section in truth/rig.json)", folder)
    st = truth.rig["stereo"]
    left = load_camera(folder / "camera.yaml")
    right = load_camera(folder / "camera_right.yaml")
    return rectified_rig(left, right, np.asarray(st["R"]), np.asarray(st["T_mm"]))

