"""Belt geometry from a clip of a chessboard lying flat on the moving belt.

1. The board is detected in the frames (sub-pixel corners) and its pose is found per frame by
   ``solvePnP`` on ideal (undistorted) normalized coordinates.
2. The belt plane is the least-squares plane through every corner of every frame (in the
   camera frame, mm), moved back by the board thickness; ``Z_b`` is its distance.
3. The travel direction is the common vanishing direction of the corner tracks: every corner
   moves along a line on the belt, whose image rays span a plane through the camera centre
   that contains the travel direction ``d``; ``d`` is the direction shared by all those
   planes (least squares). This uses image measurements only, which is what keeps belt points
   on one row of the aligned image.
4. The aligned view is built by :func:`motionstereo.belt.geometry.geometry_from_plane`; the ROI
   is proposed from the belt edges (the strongest horizontal edges above and below the
   board's track in the temporal median of aligned frames), or given as corners.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.geometry import (
    BeltGeometry,
    Roi,
    _clip_roi,
    geometry_from_plane,
    roi_from_corners,
)
from motionstereo.camera.calibrate import BoardDetector, BoardSpec, BoardView
from motionstereo.camera.media import (
    count_video_frames,
    is_video,
    iter_video_gray,
    list_images,
    read_gray,
)
from motionstereo.camera.model import CameraModel
from motionstereo.errors import InputError


def board_pose(camera: CameraModel, view: BoardView) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Board pose from one view, on ideal normalized coordinates.

    Returns:
        ``(R, t, xy)``: board-to-camera rotation ``(3, 3)``, translation ``(3,)`` mm, and the
        ideal normalized image points ``(N, 2)``.
    """
    xy = camera.undistort_normalized(camera.pixels_to_normalized(view.image_points))
    ok = np.all(np.isfinite(xy), axis=1)
    if ok.sum() < 4:
        raise InputError(f"{view.name}: board corners outside the lens model's valid field")
    obj = view.object_points[ok].astype(np.float64)
    img = xy[ok].astype(np.float64)
    K = np.eye(3)
    _, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
    R, _ = cv2.Rodrigues(rvec)
    return R, tvec.ravel(), xy


def read_board_views(
    source: str | Path | Sequence[str | Path],
    board: BoardSpec,
    *,
    max_frames: int = 120,
    keep_frames: int = 7,
    detector: BoardDetector | None = None,
) -> tuple[list[BoardView], list[np.ndarray], tuple[int, int], int]:
    """Detect the board in (up to ``max_frames`` evenly spaced) frames of a clip or folder.

    Frames are streamed: only the searched frames are decoded into detections and only
    ``keep_frames`` raw frames are kept.

    Returns:
        ``(views, raw_frames, image_size, frames_read)``; ``raw_frames`` holds up to
        ``keep_frames`` greyscale frames spread over the clip (for the ROI proposal).
    """
    det = detector or BoardDetector(board)
    video = not isinstance(source, (list, tuple)) and is_video(source)  # type: ignore[arg-type]
    if video:
        total = count_video_frames(source)  # type: ignore[arg-type]
        frames = ((f"frame {i}", g) for i, g in iter_video_gray(source))  # type: ignore[arg-type]
    else:
        files = list_images(source)  # type: ignore[arg-type]
        total = len(files)
        frames = ((f.name, read_gray(f)) for f in files)
    step = max(1, math.ceil(total / max_frames)) if total else 1
    keep_step = max(1, math.ceil(total / keep_frames)) if total else 1
    views: list[BoardView] = []
    raw: list[np.ndarray] = []
    size: tuple[int, int] | None = None
    count = 0
    for i, (name, gray) in enumerate(frames):
        count += 1
        size = size or (gray.shape[1], gray.shape[0])
        if i % keep_step == 0 and len(raw) < keep_frames:
            raw.append(gray)
        if i % step == 0 and len(views) < max_frames:
            v = det.detect(gray, name)
            if v is not None:
                views.append(v)
    if size is None:
        raise InputError("no frames could be read", str(source))
    return views, raw, size, count


def _consistent_poses(
    camera: CameraModel, views: Sequence[BoardView]
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, BoardView]]:
    """Board poses with a corner order consistent across views (a 180-degree flip undone)."""
    out = []
    ref = None
    for v in views:
        R, t, xy = board_pose(camera, v)
        if ref is None:
            ref = R[:, 0]
        elif R[:, 0] @ ref < 0 and v.ids.size == v.object_points.shape[0]:
            v = BoardView(v.name, v.image_points[::-1].copy(), v.object_points, v.ids, v.sharpness)
            R, t, xy = board_pose(camera, v)
        out.append((R, t, xy, v))
    return out


def fit_plane(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane through ``(N, 3)`` points: ``(normal away from origin, distance)``."""
    c = points.mean(0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    n = vt[2]
    if n @ c < 0:
        n = -n
    return n, float(n @ c)


def travel_direction_from_tracks(
    tracks_xy: np.ndarray, valid: np.ndarray | None = None
) -> np.ndarray:
    """Common vanishing direction of straight point tracks.

    Args:
        tracks_xy: ``(F, N, 2)`` ideal normalized positions of N points over F frames.
        valid: ``(F, N)`` bool; default: finite entries.

    Returns:
        ``(3,)`` unit direction (sign undetermined), camera frame.
    """
    N = tracks_xy.shape[1]
    if valid is None:
        valid = np.all(np.isfinite(tracks_xy), axis=2)
    normals = []
    weights = []
    for j in range(N):
        pts = tracks_xy[valid[:, j], j]
        if len(pts) < 2:
            continue
        rays = np.concatenate([pts, np.ones((len(pts), 1))], axis=1)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        _, s, vt = np.linalg.svd(rays, full_matrices=False)
        if s[1] < 1e-9:
            continue  # the point did not move
        normals.append(vt[2])
        weights.append(s[1])  # spread of the track: longer tracks weigh more
    if len(normals) < 2:
        raise InputError("the board did not move across the frames: no travel direction")
    A = np.asarray(normals) * np.asarray(weights)[:, None]
    _, _, vt = np.linalg.svd(A, full_matrices=False)
    return vt[2]


def estimate_belt_geometry(
    views: Sequence[BoardView],
    camera: CameraModel,
    *,
    raw_frames: Sequence[np.ndarray] = (),
    px_per_mm: float | None = None,
    board_thickness_mm: float = 0.0,
    roi: Roi | None = None,
    roi_corners: np.ndarray | None = None,
    propose_roi: bool = True,
    min_views: int = 3,
    refine: bool = True,
    camera_path: str | None = None,
) -> BeltGeometry:
    """Belt geometry from views of a board lying on the belt (views in time order).

    Args:
        views: chessboard detections, in time order, of the same board moving with the belt.
        camera: intrinsics.
        raw_frames: greyscale raw frames for the ROI proposal.
        px_per_mm: aligned scale (default: :func:`~motionstereo.belt.geometry.default_px_per_mm`).
        board_thickness_mm: the board's top surface is this far above the belt.
        roi: explicit ROI ``(x, y, w, h)`` in the aligned image.
        roi_corners: ``(4, 2)`` raw-image corners of the belt region (any order).
        propose_roi: propose the ROI from the belt edges when none is given.
        min_views: fewest board views accepted.
        refine: refine plane and direction by :func:`refine_rigid_travel` (recommended).
        camera_path: recorded for saving.

    Returns:
        The geometry; ``extra`` holds ``n_views``, ``plane_rms_mm`` (corner distances from
        the fitted plane), ``track_residual_px`` (RMS row deviation of corner tracks in the
        aligned image), ``track_slope_px_per_px`` and ``travel_mm`` (board travel over the
        clip).
    """
    if len(views) < min_views:
        raise InputError(f"the board was found in {len(views)} frames; at least {min_views} needed")
    poses = _consistent_poses(camera, views)
    pts3 = np.concatenate([v.object_points @ R.T + t for R, t, _, v in poses])
    n, dist = fit_plane(pts3)
    plane_rms = float(np.sqrt(np.mean((pts3 @ n - dist) ** 2)))
    # tracks: corners indexed by id (ChArUco views may miss some)
    n_obj = max(int(v.ids.max()) + 1 for *_, v in poses)
    tracks = np.full((len(poses), n_obj, 2), np.nan)
    for i, (_, _, xy, v) in enumerate(poses):
        tracks[i, v.ids] = xy
    d = travel_direction_from_tracks(tracks)
    d = d - n * (n @ d)
    d /= np.linalg.norm(d)
    cen = np.array([(v.object_points @ R.T + t).mean(0) for R, t, _, v in poses])
    if d @ (cen[-1] - cen[0]) < 0:
        d = -d
    bundle_rms = float("nan")
    if refine:
        n, dist, d, bundle_rms = refine_rigid_travel(camera, poses, n, dist, d)
    dist += float(board_thickness_mm)
    travel = float(np.linalg.norm(cen[-1] - cen[0]))
    geo = geometry_from_plane(camera, n, dist, d, px_per_mm=px_per_mm, camera_path=camera_path)
    # diagnostics in the aligned image
    al = np.full_like(tracks, np.nan)
    for i in range(len(poses)):
        ok = np.all(np.isfinite(tracks[i]), axis=1)
        q = (
            np.concatenate([tracks[i, ok], np.ones((ok.sum(), 1))], axis=1)
            @ geo.normalized_to_aligned.T
        )
        al[i, ok] = q[:, :2] / q[:, 2:3]
    resid, slope = _track_stats(al)
    geo.extra.update(
        n_views=len(poses),
        plane_rms_mm=plane_rms,
        track_residual_px=resid,
        track_slope_px_per_px=slope,
        travel_mm=travel,
        bundle_rms_px=bundle_rms,
    )
    if roi is not None:
        geo.roi = _clip_roi(tuple(int(v) for v in roi), geo.aligned_size)  # type: ignore[arg-type]
    elif roi_corners is not None:
        geo.roi = roi_from_corners(geo, roi_corners)
    elif propose_roi and len(raw_frames):
        rows = al[..., 1][np.isfinite(al[..., 1])]
        obj = poses[0][3].object_points
        square_mm = float(np.min(np.linalg.norm(obj[1:] - obj[0], axis=1)))
        pad = square_mm * geo.px_per_mm  # the board's outer squares lie beyond the corners
        geo.roi = propose_belt_roi(
            geo, raw_frames, board_rows=(float(rows.min()) - pad, float(rows.max()) + pad)
        )
    return geo


def refine_rigid_travel(
    camera: CameraModel,
    poses: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, BoardView]],
    normal: np.ndarray,
    distance_mm: float,
    direction: np.ndarray,
) -> tuple[np.ndarray, float, np.ndarray, float]:
    """Bundle adjustment of the belt plane and travel direction from all board corners.

    Model: the board lies on the plane ``n . p = Z_b`` at a fixed in-plane pose and is carried
    by ``s_i`` mm along the in-plane direction ``d`` in frame ``i``. Unknowns: the belt frame
    rotation (3), ``Z_b``, the board's in-plane pose (3) and ``s_i`` (one per frame but the
    first). Residuals: reprojection errors of every corner in the raw image, px. This is the
    maximum-likelihood estimate under image noise, which is what row-exact alignment needs.

    Returns:
        ``(normal, distance_mm, direction, rms_px)``.
    """
    from scipy.optimize import least_squares

    n0 = normal / np.linalg.norm(normal)
    d0 = direction - n0 * (n0 @ direction)
    d0 /= np.linalg.norm(d0)
    z0 = -n0
    R0 = np.stack([d0, np.cross(z0, d0), z0], axis=1)  # camera <- belt (x travel, z up)
    origin0 = distance_mm * n0
    # board pose in the belt frame from the first view
    R_first, t_first, _, _ = poses[0]
    Rb = R0.T @ R_first
    theta0 = math.atan2(Rb[1, 0], Rb[0, 0])
    off0 = R0.T @ (t_first - origin0)
    s0 = np.array([d0 @ (t - t_first) for _, t, _, _ in poses])
    obj = [v.object_points[:, :2] for *_, v in poses]
    meas = [v.image_points for *_, v in poses]
    flip = Rb[2, 2] < 0  # board z along belt -z (board seen from above: usual)

    def unpack(p: np.ndarray) -> tuple[np.ndarray, float, float, np.ndarray, np.ndarray]:
        Rc = cv2.Rodrigues(p[:3])[0] @ R0
        return Rc, float(p[3]), float(p[4]), p[5:7], np.concatenate([[0.0], p[7:]])

    def residuals(p: np.ndarray) -> np.ndarray:
        Rc, zb, th, off, s = unpack(p)
        c, si = math.cos(th), math.sin(th)
        origin = -zb * Rc[:, 2]
        out = []
        for i, (o, m) in enumerate(zip(obj, meas, strict=True)):
            y = o[:, 1] if not flip else -o[:, 1]
            bx = c * o[:, 0] - si * y + off[0] + s[i]
            by = si * o[:, 0] + c * y + off[1]
            P = origin + np.outer(bx, Rc[:, 0]) + np.outer(by, Rc[:, 1])
            out.append((camera.project(P) - m).ravel())
        r = np.concatenate(out)
        return np.where(np.isfinite(r), r, 1e3)

    p0 = np.concatenate([[0.0, 0.0, 0.0, distance_mm, theta0, off0[0], off0[1]], s0[1:]])
    if flip:
        p0[4] = math.atan2(-Rb[1, 0], Rb[0, 0])
    sol = least_squares(residuals, p0, method="lm", x_scale="jac", max_nfev=200 * p0.size)
    Rc, zb, _, _, _ = unpack(sol.x)
    rms = float(np.sqrt(np.mean(sol.fun**2)))
    return -Rc[:, 2], zb, Rc[:, 0], rms


def _track_stats(al: np.ndarray) -> tuple[float, float]:
    """RMS deviation of aligned track rows from their mean, and the pooled slope dv/du."""
    ok = np.all(np.isfinite(al), axis=2)
    du_all, dv_all, res = [], [], []
    for j in range(al.shape[1]):
        p = al[ok[:, j], j]
        if len(p) < 2:
            continue
        du_all.append(p[:, 0] - p[:, 0].mean())
        dv_all.append(p[:, 1] - p[:, 1].mean())
        res.append(p[:, 1] - p[:, 1].mean())
    if not du_all:
        return float("nan"), float("nan")
    du, dv = np.concatenate(du_all), np.concatenate(dv_all)
    slope = float((du @ dv) / max(du @ du, 1e-12))
    return float(np.sqrt(np.mean(np.concatenate(res) ** 2))), slope


def propose_belt_roi(
    geometry: BeltGeometry,
    raw_frames: Sequence[np.ndarray],
    *,
    board_rows: tuple[float, float] | None = None,
    edge_ratio: float = 4.0,
    margin_px: int = 3,
    aligner: FrameAligner | None = None,
) -> Roi:
    """Propose the belt ROI from the belt edges in the aligned image.

    The belt runs along rows, so its edges are the strongest *horizontal* edges. The temporal
    median of the aligned frames (objects and the board move, the edges do not) is
    differentiated vertically and averaged along each row over the valid pixels. Above and
    below the board's rows (the board lies on the belt) the strongest row is taken as an edge
    when it is ``edge_ratio`` times the median row strength; otherwise the ROI extends to the
    valid image. Columns: the longest run valid in every ROI row.

    Args:
        geometry: the geometry (its ROI is ignored).
        raw_frames: raw greyscale (or colour) frames.
        board_rows: ``(v_min, v_max)`` aligned rows the board occupied.
        edge_ratio: strength an edge row needs, relative to the median row.
        margin_px: the ROI stops this many pixels inside an edge.
        aligner: a prepared aligner for ``geometry``.

    Returns:
        ``(x, y, w, h)`` in the aligned image.
    """
    al = aligner or FrameAligner(geometry)
    valid = cv2.erode(al.valid_mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    imgs = []
    for f in raw_frames:
        g = f if f.ndim == 2 else cv2.cvtColor(f, cv2.COLOR_BGR2GRAY)
        imgs.append(al.align(g).astype(np.float32))
    if not imgs:
        return geometry.roi
    med = np.median(np.stack(imgs), axis=0).astype(np.float32)
    gy = np.abs(cv2.Sobel(cv2.GaussianBlur(med, (5, 5), 1.0), cv2.CV_32F, 0, 1, ksize=3))
    count = valid.sum(1)
    enough = count >= 0.25 * max(int(count.max()), 1)
    prof = np.where(enough, (gy * valid).sum(1) / np.maximum(count, 1), 0.0)
    rows = np.flatnonzero(enough)
    if rows.size == 0:
        return geometry.roi
    base = float(np.median(prof[rows])) + 1e-6
    b0, b1 = board_rows if board_rows is not None else (rows[0], rows[-1])
    top, bottom = int(rows[0]), int(rows[-1])
    above = rows[rows < b0 - 2]
    if above.size:
        k = int(above[np.argmax(prof[above])])
        if prof[k] > edge_ratio * base:
            top = k + margin_px
    below = rows[rows > b1 + 2]
    if below.size:
        k = int(below[np.argmax(prof[below])])
        if prof[k] > edge_ratio * base:
            bottom = k - margin_px
    if bottom <= top:
        return geometry.roi
    if board_rows is None:
        x, y, w, h = largest_rectangle(valid[top : bottom + 1])
        return geometry.roi if w == 0 or h == 0 else (x, y + top, w, h)
    return _largest_band_rectangle(valid, top, bottom, math.floor(b0), math.ceil(b1))


def _largest_band_rectangle(
    valid: np.ndarray, top: int, bottom: int, keep0: int, keep1: int, *, step: int = 2
) -> Roi:
    """Largest valid rectangle with rows inside ``[top, bottom]`` that spans ``[keep0, keep1]``
    (the rows the board, hence the belt's objects, travelled along)."""
    keep0, keep1 = max(keep0, top), min(keep1, bottom)
    if keep1 < keep0:
        keep0 = keep1 = (top + bottom) // 2
    bad = np.concatenate([np.zeros((1, valid.shape[1]), np.int64), np.cumsum(~valid, axis=0)])
    best: Roi = (0, 0, 0, 0)
    best_area = 0
    tops = list(range(top, keep0 + 1, step)) + [keep0]
    bottoms = list(range(bottom, keep1 - 1, -step)) + [keep1]
    for t0 in tops:
        for b in bottoms:
            cols = (bad[b + 1] - bad[t0]) == 0  # columns valid in every row t0..b
            x, w = _longest_run(cols)
            area = w * (b - t0 + 1)
            if area > best_area:
                best_area, best = area, (x, t0, w, b - t0 + 1)
    return best


def _longest_run(flags: np.ndarray) -> tuple[int, int]:
    """Start and length of the longest run of True in a 1-D bool array."""
    f = np.concatenate([[False], flags.astype(bool), [False]])
    d = np.diff(f.astype(np.int8))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    if starts.size == 0:
        return 0, 0
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k] - starts[k])


def largest_rectangle(mask: np.ndarray) -> Roi:
    """Largest axis-aligned rectangle of True pixels in a ``(H, W)`` bool mask, ``(x, y, w, h)``."""
    H, W = mask.shape
    heights = np.zeros(W + 1, dtype=np.int64)
    best = (0, 0, 0, 0)
    best_area = 0
    for r in range(H):
        heights[:W] = np.where(mask[r], heights[:W] + 1, 0)
        stack: list[int] = []
        for c in range(W + 1):
            hc = heights[c]
            while stack and heights[stack[-1]] >= hc:
                top = stack.pop()
                height = int(heights[top])
                left = stack[-1] + 1 if stack else 0
                area = height * (c - left)
                if area > best_area:
                    best_area = area
                    best = (left, r - height + 1, c - left, height)
            stack.append(c)
    return best


def estimate_from_board_clip(
    source: str | Path | Sequence[str | Path],
    camera: CameraModel,
    board: BoardSpec,
    *,
    max_frames: int = 120,
    camera_path: str | None = None,
    **kwargs: object,
) -> BeltGeometry:
    """Read a clip (video or image folder) of the board on the belt and estimate the geometry.

    Args:
        source: the clip.
        camera: intrinsics (image size must match the clip).
        board: the chessboard on the belt.
        max_frames: at most this many evenly spaced frames are searched.
        camera_path: recorded for saving.
        **kwargs: keyword tuning of :func:`estimate_belt_geometry`.
    """
    views, raw, size, _ = read_board_views(source, board, max_frames=max_frames)
    if size != camera.image_size:
        raise InputError(
            f"clip frames are {size[0]}x{size[1]} but the camera is {camera.width}x{camera.height}",
            str(source),
        )
    return estimate_belt_geometry(
        views,
        camera,
        raw_frames=raw,
        camera_path=camera_path,
        **kwargs,  # type: ignore[arg-type]
    )


__all__ = [
    "board_pose",
    "estimate_belt_geometry",
    "estimate_from_board_clip",
    "fit_plane",
    "propose_belt_roi",
    "read_board_views",
    "travel_direction_from_tracks",
]
