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

import itertools
import math
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.pipeline._workers import map_in_order, resolve_workers, run_ahead
from motionstereo.reconstruct.reproject import Reconstruction, reproject_rays
from motionstereo.stereo.matcher import DenseMatcher
from motionstereo.video.pairing import PairingStats, pair_by_time

_END = object()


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


@dataclass
class KeptBinocularPair:
    """A pair an earlier run completed (``skip_pair`` said so): not matched; its rectified
    left frame, for a segmenter that learns the belt frame by frame."""

    index: int
    frame: int
    colour_bgr: np.ndarray


class BinocularPipeline:
    """Rectify, match and reproject synchronised left/right frames.

    Args:
        rig: the calibrated :class:`~motionstereo.camera.rig.StereoRig`.
        belt: the left camera's belt geometry (for heights and the belt frame).
        preset: matcher preset.
        min_height_mm, max_height_mm: heights searched.
        workers: threads that match pairs while the next frames are decoded (None: one per
            CPU, at most two; see :func:`~motionstereo.pipeline._workers.resolve_workers`).
            The results do not depend on it.

    Attributes:
        ended_first: after :meth:`run`, ``"left"`` or ``"right"`` when that clip ran out of
            frames before the other one (the rest of the longer clip is not used), else None.
        frames_in_shorter: the shorter clip's frame count when ``ended_first`` is set.
    """

    def __init__(self, rig: Any, belt: Any, *, preset: str = "default",
                 min_height_mm: float = -15.0, max_height_mm: float = 200.0,
                 workers: int | None = None) -> None:
        if tuple(rig.left.image_size) != tuple(belt.camera.image_size):
            raise InputError("the rig's left camera and the belt geometry differ in size")
        self.rig = rig
        self.belt = belt
        self.preset = preset
        self.workers = resolve_workers(workers)
        self._local = threading.local()
        self.matcher = self._matcher()  # fails early on an unknown preset
        self.min_height_mm = min_height_mm
        self.max_height_mm = max_height_mm
        self._maps = rig.rectify_maps()
        # rectified left frame -> virtual belt camera frame
        self._R_virtual_from_rect = belt.rotation @ rig.R1.T
        self._range = self._disparity_range()
        self._rays_virtual, self._ray_depth_cam = self._ray_grids()
        self.ended_first: str | None = None
        self.pairing: PairingStats | None = None
        self.frames_in_shorter: int | None = None

    @property
    def rectification_maps(self) -> tuple[tuple[np.ndarray, np.ndarray],
                                          tuple[np.ndarray, np.ndarray]]:
        """``((left_x, left_y), (right_x, right_y))``: the ``cv2.remap`` maps from the raw
        frames to the rectified grids (``(H, W)`` each, as the rig's
        :meth:`~motionstereo.camera.rig.StereoRig.rectify_maps`)."""
        return self._maps

    @property
    def disparity_range(self) -> tuple[int, int]:
        """``(min_disparity, num_disparities)`` (px) searched: the belt plane and the top of
        the height range in view, two px of margin either side."""
        return self._range

    @property
    def rotation_virtual_from_rectified(self) -> np.ndarray:
        """``(3, 3)``: rectified left camera frame -> the belt's virtual camera frame."""
        return self._R_virtual_from_rect

    def _matcher(self) -> Any:
        """The calling thread's matcher (a matcher keeps per-call work buffers)."""
        matcher = getattr(self._local, "matcher", None)
        if matcher is None:
            matcher = self._local.matcher = DenseMatcher(self.preset)
        return matcher

    def _ray_grids(self) -> tuple[np.ndarray, np.ndarray]:
        """Per rectified pixel: its ray at unit rectified depth in the virtual belt camera
        (``(H, W, 3)``) and that ray's left-camera depth (``(H, W)``), both float64, C order."""
        w, h = self.rig.rectified_size
        K = self.rig.P1
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
        rays = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1],
                         np.ones_like(uu)], axis=-1)
        # the left camera's Z of a rectified point P is the third row of R1^T P
        return (np.ascontiguousarray(rays @ self._R_virtual_from_rect.T),
                np.ascontiguousarray(rays @ self.rig.R1[:, 2]))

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

    def _check_frame(self, side: str, frame: int, image: np.ndarray, camera: Any) -> None:
        w, h = camera.image_size
        if image.ndim not in (2, 3) or image.shape[:2] != (h, w):
            raise InputError(f"{side} frame {frame} is {image.shape[1]}x{image.shape[0]} px, "
                             f"the rig's {side} camera is {w}x{h} px")

    def match_frames(self, index: int, frame: int, left: np.ndarray,
                     right: np.ndarray) -> BinocularResult:
        """Rectify, match and reproject one synchronised pair.

        Args:
            index: pair index (as written in the products).
            frame: frame index in both clips.
            left, right: raw ``HxW`` or ``HxWx3`` uint8 frames of the rig's cameras.

        Raises:
            InputError: a frame of another size than its camera.
        """
        self._check_frame("left", frame, left, self.rig.left)
        self._check_frame("right", frame, right, self.rig.right)
        t0 = time.perf_counter()
        (lx, ly), (rx, ry) = self._maps
        rl = cv2.remap(left, lx, ly, cv2.INTER_LINEAR)
        rr = cv2.remap(right, rx, ry, cv2.INTER_LINEAR)
        t1 = time.perf_counter()
        min_d, num_d = self._range
        res = self._matcher().match(rl, rr, min_disparity=min_d, num_disparities=num_d)
        t2 = time.perf_counter()
        rec = self.reproject(res.disparity_px)
        t3 = time.perf_counter()
        return BinocularResult(index, frame, res.disparity_px.astype(np.float32),
                               res.confidence.astype(np.float32), res.validity, rec, rl,
                               {"rectify": t1 - t0, "match": t2 - t1, "reproject": t3 - t2})

    def reproject(self, disparity_px: np.ndarray) -> Reconstruction:
        """Heights, left-camera depth and belt-frame xyz (mm) of a rectified disparity map.

        Args:
            disparity_px: ``(H, W)`` disparity on the rectified left grid, NaN where invalid.

        Returns:
            A :class:`~motionstereo.reconstruct.reproject.Reconstruction` (float32, NaN where
            the disparity is invalid).
        """
        d = np.ascontiguousarray(disparity_px, np.float32)
        if d.shape != self._ray_depth_cam.shape:
            raise InputError(f"disparity map is {d.shape}, the rectified grid "
                             f"{self._ray_depth_cam.shape}")
        h, w = d.shape
        height = np.empty((h, w), np.float32)
        depth = np.empty((h, w), np.float32)
        xyz = np.empty((h, w, 3), np.float32)
        reproject_rays(d, float(self.rig.focal_px * self.rig.baseline_mm),
                       float(self.rig.P1[0, 2] - self.rig.P2[0, 2]), self._rays_virtual,
                       self._ray_depth_cam, float(self.belt.belt_distance_mm), height, depth,
                       xyz)
        return Reconstruction(height, depth, xyz)

    def _frame_pairs(self, left_frames: Iterable[tuple[float, np.ndarray]],
                     right_frames: Iterable[tuple[float, np.ndarray]], stride: int,
                     max_pairs: int | None, pair_tolerance_s: float | None,
                     ) -> Iterator[tuple[int, int, np.ndarray, np.ndarray]]:
        """``(pair index, frame, left, right)`` for every ``stride``-th frame of both clips."""
        if stride < 1:
            raise InputError(f"stride must be >= 1, got {stride}")
        self.ended_first, self.frames_in_shorter = None, None
        self.pairing = PairingStats() if pair_tolerance_s is not None else None
        # each frame carries its index in its own clip, the pair records the left one
        lefts = ((t, (k, f)) for k, (t, f) in enumerate(left_frames))
        rights = ((t, (k, f)) for k, (t, f) in enumerate(right_frames))
        if self.pairing is not None:
            both: Iterable[Any] = pair_by_time(lefts, rights, tolerance_s=float(pair_tolerance_s),
                                               stats=self.pairing)
        else:
            both = itertools.zip_longest(lefts, rights, fillvalue=_END)
        emitted = 0
        for i, (left, right) in enumerate(both):
            if left is _END or right is _END:
                self.ended_first = "left" if left is _END else "right"
                self.frames_in_shorter = i
                return
            if i % stride:
                continue
            (frame, left_image), (_, right_image) = left[1], right[1]
            yield emitted, frame, left_image, right_image
            emitted += 1
            if max_pairs is not None and emitted >= max_pairs:
                return

    def run(self, left_frames: Iterable[tuple[float, np.ndarray]],
            right_frames: Iterable[tuple[float, np.ndarray]], *, stride: int = 1,
            max_pairs: int | None = None, pair_tolerance_s: float | None = None,
            skip_pair: Callable[[int], bool] | None = None,
            ) -> Iterator[BinocularResult | KeptBinocularPair]:
        """Match frame ``i`` of the left stream with frame ``i`` of the right stream.

        With ``pair_tolerance_s`` frames are paired by time stamp instead (see
        :func:`~motionstereo.video.pairing.pair_by_time`; what was left unpaired is in
        ``self.pairing``), for image folders whose recorders dropped different frames.

        With ``workers > 1`` both clips are decoded in a read-ahead thread and pairs are
        matched in a pool, at most ``workers`` in flight; results come out in frame order and
        are the same as with one thread.

        ``skip_pair(pair_index)`` True (resume: an earlier run wrote the pair): the pair is
        not matched, a :class:`KeptBinocularPair` stands in its place.

        Yields:
            One :class:`BinocularResult` (or :class:`KeptBinocularPair`) per pair, in order.
        """
        pairs: Iterator[Any] = self._frame_pairs(left_frames, right_frames, stride, max_pairs,
                                                 pair_tolerance_s)
        if self.workers > 1:
            pairs = run_ahead(pairs, depth=2)
        items = pairs if skip_pair is None else (
            (*pair, skip_pair(pair[0])) for pair in pairs)  # asked in the calling thread
        function = self.match_frames if skip_pair is None else self._match_or_keep
        try:
            yield from map_in_order(function, items, workers=self.workers)
        finally:
            pairs.close()  # stops the read-ahead thread when the caller stops early

    def _match_or_keep(self, index: int, frame: int, left: np.ndarray, right: np.ndarray,
                       keep: bool) -> BinocularResult | KeptBinocularPair:
        """:meth:`match_frames`, or only the rectified left frame of a kept pair."""
        if not keep:
            return self.match_frames(index, frame, left, right)
        self._check_frame("left", frame, left, self.rig.left)
        (lx, ly), _ = self._maps
        return KeptBinocularPair(index, frame, cv2.remap(left, lx, ly, cv2.INTER_LINEAR))
