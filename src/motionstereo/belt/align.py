"""Raw camera frame -> aligned belt image in one ``cv2.remap``.

The lens undistortion and the belt homography are composed into a single float map, computed
once: for each aligned pixel ``q``, the ideal normalized ray is ``(H K_u)^-1 q`` and the raw
pixel is the camera's (distorting) projection of that ray.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np

from motionstereo.belt.geometry import BeltGeometry
from motionstereo.errors import InputError

_OUTSIDE = -16.0  # map value that lands outside every image (border value)
#: the least room past an end of the belt ROI along the belt (a share of the ROI's length)
#: that the processing grid is given: a top-down camera sees a sliver past the ROI's ends
#: (lab-sd 18 and 7 px of 649, sea 14 and 49 of 850), which holds no more whole views but
#: moves every match (the matcher's paths start elsewhere): a 260 mm cylinder on
#: mixed-grey-sd read 99-114 mm long instead of 100-107; an oblique camera's view reaches
#: far past them (oblique-sd: 172 and 165 px of 713)
ROOM_ALONG_MIN_SHARE = 0.1


class FrameAligner:
    """Maps raw (distorted) frames to the aligned belt image and points both ways.

    Args:
        geometry: the belt geometry (with its camera).
        interpolation: ``cv2.INTER_LINEAR`` (default) or ``cv2.INTER_CUBIC``, ...
        border_value: fill for aligned pixels that see nothing of the raw frame.
        crop_to_roi: :meth:`align` returns only the ROI.
        rows_per_chunk: the map is built this many rows at a time (memory).
    """

    def __init__(
        self,
        geometry: BeltGeometry,
        *,
        interpolation: int = cv2.INTER_LINEAR,
        border_value: float = 0.0,
        crop_to_roi: bool = False,
        rows_per_chunk: int = 256,
    ) -> None:
        self.geometry = geometry
        self.interpolation = interpolation
        self.border_value = border_value
        self.crop_to_roi = crop_to_roi
        self._M = geometry.normalized_to_aligned
        self._Minv = np.linalg.inv(self._M)
        self.map_x, self.map_y = self._build_maps(rows_per_chunk)
        w, h = geometry.camera.image_size
        self.valid_mask = (
            (self.map_x >= -0.5)
            & (self.map_x <= w - 0.5)
            & (self.map_y >= -0.5)
            & (self.map_y <= h - 0.5)
        ) & self._round_trip_ok()

    @property
    def output_size(self) -> tuple[int, int]:
        """``(width, height)`` of what :meth:`align` returns."""
        if self.crop_to_roi:
            return self.geometry.roi[2], self.geometry.roi[3]
        return self.geometry.aligned_size

    def _build_maps(self, rows_per_chunk: int) -> tuple[np.ndarray, np.ndarray]:
        W, H = self.geometry.aligned_size
        map_x = np.empty((H, W), dtype=np.float32)
        map_y = np.empty((H, W), dtype=np.float32)
        u = np.arange(W, dtype=np.float64)
        for r0 in range(0, H, rows_per_chunk):
            r1 = min(H, r0 + rows_per_chunk)
            vv, uu = np.meshgrid(np.arange(r0, r1, dtype=np.float64), u, indexing="ij")
            raw = self._aligned_to_raw(np.stack([uu.ravel(), vv.ravel()], axis=1))
            raw[~np.all(np.isfinite(raw), axis=1)] = _OUTSIDE
            map_x[r0:r1] = raw[:, 0].reshape(r1 - r0, W)
            map_y[r0:r1] = raw[:, 1].reshape(r1 - r0, W)
        return map_x, map_y

    def _round_trip_ok(self, *, step: int = 4, tol_px: float = 0.5) -> np.ndarray:
        """Aligned pixels whose raw source maps back onto them (within ``tol_px``).

        A strong barrel model folds back beyond its valid radius: the map then samples raw
        pixels that belong elsewhere (static garbage that would vote for a zero belt travel
        and match as a wrong depth). Evaluated every ``step`` pixels, with a one-step margin.
        """
        H, W = self.map_x.shape
        vv, uu = np.mgrid[0:H:step, 0:W:step]
        q = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64)
        raw = np.stack([self.map_x[vv, uu].ravel(), self.map_y[vv, uu].ravel()], axis=1)
        raw = raw.astype(np.float64)
        raw[raw[:, 0] == _OUTSIDE] = np.nan
        with np.errstate(invalid="ignore"):
            err = np.linalg.norm(self.raw_to_aligned(raw) - q, axis=1)
        ok = (np.isfinite(err) & (err <= tol_px)).reshape(vv.shape).astype(np.uint8)
        ok = cv2.erode(ok, np.ones((3, 3), np.uint8))
        big = cv2.resize(ok, (ok.shape[1] * step, ok.shape[0] * step),
                         interpolation=cv2.INTER_NEAREST)
        return big[:H, :W] != 0

    # ------------------------------------------------------------------ images
    def align(self, frame: np.ndarray) -> np.ndarray:
        """Remap one raw frame ``(h, w[, C])`` to the aligned image ``(H, W[, C])``."""
        cam = self.geometry.camera
        if frame.shape[1] != cam.width or frame.shape[0] != cam.height:
            raise InputError(
                f"frame is {frame.shape[1]}x{frame.shape[0]}, the camera is "
                f"{cam.width}x{cam.height}"
            )
        mx, my = self.map_x, self.map_y
        if self.crop_to_roi:
            x, y, w, h = self.geometry.roi
            mx, my = mx[y : y + h, x : x + w], my[y : y + h, x : x + w]
        return cv2.remap(
            frame,
            mx,
            my,
            self.interpolation,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=self.border_value,
        )

    # ------------------------------------------------------------------ points
    def _aligned_to_raw(self, uv: np.ndarray) -> np.ndarray:
        q = np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ self._Minv.T
        q[~(q[:, 2] > 0)] = np.nan  # beyond the horizon: not on the belt in front
        return self.geometry.camera.project(q)

    def aligned_to_raw(self, uv_aligned: np.ndarray) -> np.ndarray:
        """Aligned pixels ``(N, 2)`` (full aligned image) -> raw distorted pixels ``(N, 2)``."""
        return self._aligned_to_raw(np.asarray(uv_aligned, dtype=np.float64).reshape(-1, 2))

    def raw_to_aligned(self, uv_raw: np.ndarray) -> np.ndarray:
        """Raw distorted pixels ``(N, 2)`` -> aligned pixels ``(N, 2)`` (full aligned image)."""
        cam = self.geometry.camera
        xy = cam.undistort_normalized(cam.pixels_to_normalized(np.asarray(uv_raw, float)))
        q = np.concatenate([xy, np.ones((len(xy), 1))], axis=1) @ self._M.T
        with np.errstate(divide="ignore", invalid="ignore"):
            out = q[:, :2] / q[:, 2:3]
        out[~(q[:, 2] > 0)] = np.nan
        return out


def object_room_roi(aligner: FrameAligner, max_height_mm: float) -> tuple[int, int, int, int]:
    """The aligned-image rectangle where an object up to ``max_height_mm`` tall can appear.

    The aligned image is the belt plane seen from the camera centre, so a point ``h`` above
    belt position ``p`` appears where its ray meets the plane: ``c + (p - c) Z_b / (Z_b - h)``
    about the nadir ``c``. A tall object near the belt's edge, or any object under an oblique
    camera, therefore shows beyond the belt's ROI (towards and away from the nadir). The room
    is the belt ROI together with its image lifted to ``max_height_mm``, across the travel
    and along it, cut to the rows and columns the camera sees: an object near the ROI's end
    along the belt shows past it too (issue 19: on ``oblique-sd`` the grid's ends cut the box
    in 10 of the 38 pairs whose frames show all of it), and its counterpart in the earlier
    frame lies further back still. The ROI's rectangle along the belt is set by the belt's
    near edge, where the view is narrowest: the far edge and a tall object's top are seen
    further. An end gains room only where it reaches at least
    :data:`ROOM_ALONG_MIN_SHARE` of the ROI's length past it; one that does reaches as far
    as an object standing on the belt the camera sees past the ROI's end can show (the belt
    goes on there; the ROI's corners lifted stop short: on ``oblique-sd`` the cylinder's top,
    its foot 13 px past the ROI's end, showed past them in the earlier frame of a pair and
    was cut by the room although the camera saw all of it), cut to the columns the camera
    sees on the room's rows.

    Args:
        aligner: the aligner of the belt geometry (its ``roi`` is the belt).
        max_height_mm: the tallest object, mm (>= 0, below the camera).

    Returns:
        ``(x, y, w, h)`` in the aligned image; the belt ROI when nothing more is seen.

    Raises:
        InputError: a height at or above the camera.
    """
    g = aligner.geometry
    z_b = float(g.belt_distance_mm)
    if not 0 <= max_height_mm < z_b:
        raise InputError(f"max height {max_height_mm} mm must lie between the belt and the "
                         f"camera ({z_b:.0f} mm above it)")
    x, y, w, h = g.roi
    nadir = g.aligned_camera_matrix[:2, 2]
    corners = np.array([[x, y], [x + w, y + h]], dtype=np.float64)
    lifted = nadir + (corners - nadir) * (z_b / (z_b - max_height_mm))
    lo = np.floor(np.minimum(corners.min(0), lifted.min(0)) + 1e-6)
    hi = np.ceil(np.maximum(corners.max(0), lifted.max(0)) - 1e-6)
    # the rows seen in every column the room may take (a tall point beside the ROI's end
    # is seen on rows the ROI's own columns do not reach: 8 px of a 30 degree view)
    c0, c1 = int(max(lo[0], 0)), int(min(hi[0], aligner.valid_mask.shape[1]))
    rows = np.flatnonzero(aligner.valid_mask[:, min(c0, x) : max(c1, x + w)].any(axis=1))
    if rows.size == 0:
        return g.roi
    y0 = int(max(lo[1], min(y, rows[0])))
    y1 = int(min(hi[1], max(y + h, rows[-1] + 1)))
    cols = np.flatnonzero(aligner.valid_mask[y0:y1].any(axis=0))
    x0 = int(max(lo[0], min(x, cols[0])))
    x1 = int(min(hi[0], max(x + w, cols[-1] + 1)))
    # an end gains room only where it is worth it (see ROOM_ALONG_MIN_SHARE); one that does
    # reaches as far as an object standing on the belt the camera sees past it can show
    far0, far1 = _lifted_seen_belt(aligner, max_height_mm)
    x0 = x if x - x0 < ROOM_ALONG_MIN_SHARE * w else int(max(far0, cols[0]))
    x1 = x + w if x1 - (x + w) < ROOM_ALONG_MIN_SHARE * w else int(min(far1, cols[-1] + 1))
    return x0, y0, x1 - x0, y1 - y0


def _lifted_seen_belt(aligner: FrameAligner, max_height_mm: float) -> tuple[float, float]:
    """The aligned columns between which a point up to ``max_height_mm`` above the belt the
    camera sees (on the ROI's rows, past its ends too: the belt goes on there) can show."""
    g = aligner.geometry
    x, y, w, h = g.roi
    z_b = float(g.belt_distance_mm)
    seen = np.flatnonzero(aligner.valid_mask[y : y + h].any(axis=0))
    if seen.size == 0:
        return float(x), float(x + w)
    nadir_u = float(g.aligned_camera_matrix[0, 2])
    scale = z_b / (z_b - max_height_mm)
    ends = nadir_u + (np.array([seen[0], seen[-1] + 1], float) - nadir_u) * scale
    return (math.floor(min(ends.min(), seen[0]) + 1e-6),
            math.ceil(max(ends.max(), seen[-1] + 1) - 1e-6))


def with_object_room(aligner: FrameAligner, max_height_mm: float) -> FrameAligner:
    """A copy of ``aligner`` whose geometry's ROI is :func:`object_room_roi` (same maps)."""
    room = object_room_roi(aligner, max_height_mm)
    copy = object.__new__(FrameAligner)
    copy.__dict__.update(aligner.__dict__)
    copy.geometry = replace(aligner.geometry, roi=room)
    copy.crop_to_roi = True
    return copy
