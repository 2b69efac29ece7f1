"""Belt geometry from a binocular clip of the running belt (no board on the belt).

The rig measures depth, the belt's motion says which points are belt:

1. A handful of frame pairs spread over the clip (frames ``k`` and ``k + gap`` of both
   cameras) are rectified with the rig.
2. Corners are found on the rectified left frame ``k``, matched into the right frame along
   their row (coarse disparity from StereoSGBM at half resolution, refined by Lucas-Kanade
   and checked backwards), tracked into left frame ``k + gap`` (Lucas-Kanade started from
   the strongest peaks of the two frames' phase correlation, checked backwards) and matched
   into right frame ``k + gap``: two 3D points per corner, in the LEFT camera frame.
3. Belt points move like the belt: one common 3D translation per sample. Corners that stay
   put (the surroundings) or move otherwise (mismatches) are dropped.
4. The belt plane: a plane in space is a plane in ``(u, v, disparity)`` of a rectified pair
   (``d = a u + b v + c``), and the disparity is what was measured. RANSAC on the
   disparities of all samples pooled (the camera and the belt plane are fixed), then least
   squares on the inliers with the inlier band re-set from their robust spread: the dominant
   plane; objects on the belt and mismatches are outliers. The belt carries whatever moves
   like it: a plane with many of the moving points beneath it is an object's face (a plain
   belt, whose only stereo points are on the objects) and is refused.
5. Travel: the belt points' displacements on the fitted plane (their left rays intersected
   with it: image positions and the plane, no single-point depth noise), robustly averaged
   per sample; the travel direction is their mean, in the plane. (The vanishing direction of
   two-frame tracks, which the board method uses, tilts out of the plane by several tenths of
   a degree for a 0.01 px flow bias; the plane pins that component down.)
6. :func:`~motionstereo.belt.geometry.geometry_from_plane` for the left camera, and the ROI
   from the rows the belt points cover in the aligned image.

Entry point: :func:`estimate_from_rig_clip`; :func:`estimate_from_rig_samples` works on
frames already read.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.estimate import largest_rectangle
from motionstereo.belt.geometry import BeltGeometry, Roi, _clip_roi, geometry_from_plane
from motionstereo.camera.media import is_video
from motionstereo.camera.rig import StereoRig, compensate_time_offset
from motionstereo.errors import InputError
from motionstereo.video.pairing import pair_by_time, pairing_tolerance_s
from motionstereo.video.source import FolderTiming, VideoSource, open_source

Frame = tuple[float, np.ndarray]

#: what a belt without stereo points needs instead (named in the refusals)
_PLAIN_BELT_HINT = ("a plain belt needs a board lying on it (--board, --square-mm) or "
                    "--corners with --belt-width-mm, on the left clip")

#: names the left and right clips of a binocular clip folder may have (the renderer's layout)
_SIDE_NAMES = {"left": ("left", "cam0", "l"), "right": ("right", "cam1", "r")}


@dataclass(frozen=True)
class FramePair:
    """One synchronised frame of both cameras.

    Attributes:
        index: frame index in the clips.
        t_s: the left frame's time stamp, s.
        left: raw left frame (``(H, W)`` or ``(H, W, 3)`` uint8).
        right: raw right frame.
    """

    index: int
    t_s: float
    left: np.ndarray
    right: np.ndarray


@dataclass(frozen=True)
class RigBeltSettings:
    """Tuning of :func:`estimate_from_rig_samples`.

    Attributes:
        max_corners: corners sought per sample.
        tiles: ``(columns, rows)`` of the tiles the corners are sought in.
        min_corner_distance_px: spacing of the corners.
        lk_window_px: Lucas-Kanade window side.
        max_row_error_px: largest row difference of a stereo match (rows are epipolar).
        max_round_trip_px: largest forward-backward error of a Lucas-Kanade track or match.
        min_motion_px: image motion below which a corner counts as static.
        plane_threshold_px: RANSAC disparity band (the least-squares band then follows the
            inliers' robust spread, at least ``min_band_px``).
        min_band_px: narrowest disparity band of the final inliers.
        ransac_iterations: RANSAC draws.
        min_belt_points: fewest belt points accepted.
        max_off_plane_deg: largest angle between the belt points' common motion and their
            plane.
        min_coverage: smallest part of the image the belt points must span (their bounding
            box, 1st to 99th percentile).
        max_beneath_fraction: largest share of the moving points that may lie beneath the
            plane (farther from the camera by more than ``plane_threshold_px`` of disparity):
            the belt carries everything that moves like it, so a plane with many moving
            points beneath it is an object's face.
        roi_margin_mm: the ROI stops this far inside the outermost belt points.
        seed: RANSAC random seed (the result is deterministic).
    """

    max_corners: int = 3000
    tiles: tuple[int, int] = (6, 4)
    min_corner_distance_px: float = 6.0
    lk_window_px: int = 15
    max_row_error_px: float = 0.5
    max_round_trip_px: float = 0.15
    min_motion_px: float = 1.0
    plane_threshold_px: float = 1.0
    min_band_px: float = 0.15
    ransac_iterations: int = 400
    min_belt_points: int = 50
    max_off_plane_deg: float = 2.0
    min_coverage: float = 0.1
    max_beneath_fraction: float = 0.02
    roi_margin_mm: float = 10.0
    seed: int = 0


# ------------------------------------------------------------------------------ reading
def binocular_clip_paths(clip: str | Path, right: str | Path | None = None) -> tuple[Path, Path]:
    """The left and right clips of a binocular clip.

    Args:
        clip: a folder holding ``left.*`` and ``right.*`` (videos or image folders: the
            renderer's layout), or the left video / image folder itself when ``right`` is given.
        right: the right clip.

    Returns:
        ``(left, right)`` paths.

    Raises:
        InputError: naming the clip when a side cannot be found.
    """
    clip = Path(clip)
    if right is not None:
        if not clip.exists():
            raise InputError("left clip not found", clip)
        if not Path(right).exists():
            raise InputError("right clip not found", right)
        return clip, Path(right)
    if not clip.is_dir():
        raise InputError(
            "not a binocular clip folder (it must hold left.* and right.* videos or image "
            "folders); for a single left video give the right one with --right", clip)
    found: dict[str, Path] = {}
    for side, names in _SIDE_NAMES.items():
        for entry in sorted(clip.iterdir()):
            if entry.stem.lower() in names and (entry.is_dir() or is_video(entry)):
                found[side] = entry
                break
        if side not in found:
            raise InputError(f"no {side} clip ({side}.mp4 or a {side}/ image folder) in the "
                             "binocular clip folder", clip)
    return found["left"], found["right"]


def sample_frame_starts(n_frames: int, n_samples: int, gap_frames: int = 1) -> list[int]:
    """Frame indices ``k`` of ``n_samples`` pairs ``(k, k + gap_frames)`` spread over a clip.

    Args:
        n_frames: frames in the clip.
        n_samples: pairs wanted (fewer when the clip is short).
        gap_frames: frames between the two frames of a pair.

    Returns:
        Sorted distinct start indices.
    """
    last = n_frames - 1 - gap_frames
    if last < 0 or n_samples < 1:
        return []
    if n_samples == 1 or last == 0:
        return [last // 2]
    return sorted({round(i * last / (n_samples - 1)) for i in range(n_samples)})


def _frame_count(source: VideoSource) -> int:
    count = getattr(source, "frame_count", None) or len(getattr(source, "files", ()))
    return int(count) if count else sum(1 for _ in source)


def _synchronised(left: VideoSource, right: VideoSource) -> Iterator[tuple[Frame, Frame]]:
    """Frame pairs of the two clips, paired as ``run-binocular`` pairs them
    (:func:`~motionstereo.video.pairing.pairing_tolerance_s`)."""
    tolerance_s = pairing_tolerance_s(left, right)
    if tolerance_s is not None:
        return pair_by_time(left, right, tolerance_s=tolerance_s)
    return zip(left, right, strict=False)


def read_sample_frames(
    left: str | Path,
    right: str | Path,
    *,
    n_samples: int = 6,
    gap_frames: int = 1,
    timing: FolderTiming | None = None,
    right_timing: FolderTiming | None = None,
) -> list[tuple[FramePair, FramePair]]:
    """Read ``n_samples`` pairs of frames ``(k, k + gap_frames)`` spread over the clips.

    Both clips are streamed with :func:`~motionstereo.video.source.open_source`, the readers
    of ``run-binocular`` (image folders timed by ``timing`` and paired by time stamp);
    only the sampled frames are kept.

    Args:
        left, right: the clips (videos or image folders).
        n_samples: frame pairs wanted.
        gap_frames: frames between the two frames of a pair.
        timing: how image folders are timed (default: a ``timestamps.csv`` inside).
        right_timing: the right folder's timing (default: ``timing``).

    Raises:
        InputError: a clip cannot be read, or it has fewer than ``gap_frames + 1`` frames.
    """
    timing = timing or FolderTiming()
    sources = (open_source(left, **timing.as_kwargs()),
               open_source(right, **(right_timing or timing).as_kwargs()))
    n = min(_frame_count(x) for x in sources)
    starts = sample_frame_starts(n, n_samples, gap_frames)
    if not starts:
        raise InputError(f"the clip has {n} frame(s); at least {gap_frames + 1} needed", left)
    wanted = set(starts) | {k + gap_frames for k in starts}
    kept: dict[int, FramePair] = {}
    for i, ((t_s, a), (_, b)) in enumerate(_synchronised(*sources)):
        if i in wanted:
            kept[i] = FramePair(i, float(t_s), a, b)
        if i >= max(wanted):
            break
    return [(kept[k], kept[k + gap_frames]) for k in starts
            if k in kept and k + gap_frames in kept]


# ------------------------------------------------------------------------------ matching
def _gray(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def rectified_gray(rig: StereoRig, pair: FramePair) -> tuple[np.ndarray, np.ndarray]:
    """The pair rectified with the rig, in grey."""
    left, right = rig.rectify(_gray(pair.left), _gray(pair.right))
    return left, right


def _valid_rectified(rig: StereoRig, *, erode_px: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Rectified pixels that see the raw left / right image (eroded by ``erode_px``)."""
    out = []
    for cam, side in ((rig.left, 0), (rig.right, 1)):
        ones = np.full((cam.height, cam.width), 255, np.uint8)
        pair = (ones, ones)
        rect = rig.rectify(*pair)[side]
        k = 2 * erode_px + 1
        out.append(cv2.erode(rect, np.ones((k, k), np.uint8)) == 255)
    return out[0], out[1]


def find_corners(gray: np.ndarray, mask: np.ndarray, settings: RigBeltSettings) -> np.ndarray:
    """Shi-Tomasi corners ``(N, 2)`` float32 inside ``mask``, sought tile by tile.

    Each tile of a ``settings.tiles`` grid gets its share of ``max_corners`` with a quality
    relative to its own strongest corner, so a faint belt keeps its corners beside strongly
    textured surroundings.
    """
    h, w = gray.shape
    nx, ny = settings.tiles
    per_tile = max(1, settings.max_corners // (nx * ny))
    m = mask.astype(np.uint8) * 255
    out = []
    pad = 8  # tiles overlap so that corners near their borders are found
    for j in range(ny):
        for i in range(nx):
            x0, x1 = i * w // nx, (i + 1) * w // nx
            y0, y1 = j * h // ny, (j + 1) * h // ny
            a0, a1, b0, b1 = max(0, x0 - pad), min(w, x1 + pad), max(0, y0 - pad), min(h, y1 + pad)
            pts = cv2.goodFeaturesToTrack(gray[b0:b1, a0:a1], per_tile, 0.01,
                                          settings.min_corner_distance_px,
                                          mask=np.ascontiguousarray(m[b0:b1, a0:a1]),
                                          blockSize=5)
            if pts is None:
                continue
            pts = pts.reshape(-1, 2) + np.float32([a0, b0])
            core = ((pts[:, 0] >= x0) & (pts[:, 0] < x1) & (pts[:, 1] >= y0)
                    & (pts[:, 1] < y1))
            out.append(pts[core])
    return np.concatenate(out) if out else np.zeros((0, 2), np.float32)


def _lk(prev: np.ndarray, curr: np.ndarray, pts: np.ndarray, guess: np.ndarray,
        settings: RigBeltSettings, levels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lucas-Kanade from ``guess`` with a backward check: ``(positions, ok, round-trip
    error px)``."""
    win = (settings.lk_window_px, settings.lk_window_px)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-3)
    p0 = np.ascontiguousarray(pts, np.float32).reshape(-1, 1, 2)
    g = np.ascontiguousarray(guess, np.float32).reshape(-1, 1, 2)
    p1, st, _ = cv2.calcOpticalFlowPyrLK(prev, curr, p0, g.copy(), winSize=win,
                                         maxLevel=levels, criteria=crit,
                                         flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(curr, prev, p1, p0.copy(), winSize=win,
                                            maxLevel=levels, criteria=crit,
                                            flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    p1, back = p1.reshape(-1, 2).astype(np.float64), back.reshape(-1, 2)
    err = np.linalg.norm(back - pts, axis=1)
    h, w = curr.shape[:2]
    inside = (p1[:, 0] >= 0) & (p1[:, 0] <= w - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= h - 1)
    ok = (st.ravel() == 1) & (st2.ravel() == 1) & (err < settings.max_round_trip_px) & inside
    return p1, ok, err


def coarse_disparity_px(left: np.ndarray, right: np.ndarray, *,
                        max_disparity_px: int) -> np.ndarray:
    """StereoSGBM at half resolution, scaled back: a float32 disparity map (NaN invalid).

    Only a starting point for the sub-pixel matching of the corners.
    """
    a, b = cv2.pyrDown(left), cv2.pyrDown(right)
    num = max(16, 16 * math.ceil(max_disparity_px / 2 / 16))
    # SGBM leaves its first ``num`` columns without a disparity: pad the pair on the left
    a = cv2.copyMakeBorder(a, 0, 0, num, 0, cv2.BORDER_REPLICATE)
    b = cv2.copyMakeBorder(b, 0, 0, num, 0, cv2.BORDER_REPLICATE)
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=num, blockSize=5,
                                 P1=8 * 25, P2=32 * 25, uniquenessRatio=5,
                                 disp12MaxDiff=2, mode=cv2.STEREO_SGBM_MODE_SGBM)
    d = sgbm.compute(a, b).astype(np.float32)[:, num:] / 16.0
    d[d <= 0] = np.nan
    full = cv2.resize(d, (left.shape[1], left.shape[0]), interpolation=cv2.INTER_NEAREST)
    return 2.0 * full


def match_along_rows(
    left: np.ndarray, right: np.ndarray, pts: np.ndarray, disparity_px: np.ndarray,
    settings: RigBeltSettings,
) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel disparities of corners of the rectified left image.

    Args:
        left, right: the rectified grey pair.
        pts: ``(N, 2)`` corners in ``left``.
        disparity_px: ``(N,)`` starting disparities (NaN: not matched).
        settings: the tuning.

    Returns:
        ``(disparity_px, ok)``: ``u_left - u_right`` and where the match passed the backward
        and row checks.
    """
    start = np.isfinite(disparity_px)
    guess = pts - np.column_stack([np.where(start, disparity_px, 0.0), np.zeros(len(pts))])
    q, ok, _ = _lk(left, right, pts, guess, settings, levels=1)
    ok &= start & (np.abs(q[:, 1] - pts[:, 1]) < settings.max_row_error_px)
    d = pts[:, 0] - q[:, 0]
    ok &= d > 0
    return d, ok


def shift_candidates_px(prev: np.ndarray, curr: np.ndarray, mask: np.ndarray,
                        *, count: int = 3, min_shift_px: float = 1.5) -> list[np.ndarray]:
    """The strongest phase-correlation peaks of ``curr`` against ``prev``, beyond
    ``min_shift_px`` of no motion (the static surroundings' peak), as ``(du, dv)``.

    Starting points of the corner tracking when the belt moves more than Lucas-Kanade
    reaches on its own.
    """
    a = np.where(mask, prev, 0).astype(np.float32)
    b = np.where(mask, curr, 0).astype(np.float32)
    win = cv2.createHanningWindow((a.shape[1], a.shape[0]), cv2.CV_32F)
    fa = np.fft.rfft2((a - a[mask].mean()) * win)
    fb = np.fft.rfft2((b - b[mask].mean()) * win)
    cross = fb * np.conj(fa)
    surface = np.fft.irfft2(cross / np.maximum(np.abs(cross), 1e-9), s=a.shape)
    surface = np.fft.fftshift(surface)
    h, w = surface.shape
    cy, cx = h // 2, w // 2
    vv, uu = np.mgrid[0:h, 0:w]
    surface[np.hypot(uu - cx, vv - cy) < min_shift_px] = -np.inf
    peaks = []
    for _ in range(count):
        k = int(np.argmax(surface))
        v, u = divmod(k, w)
        if not np.isfinite(surface[v, u]):
            break
        peaks.append(np.array([u - cx, v - cy], np.float64))
        surface[max(0, v - 3):v + 4, max(0, u - 3):u + 4] = -np.inf
    return peaks


def track_corners(
    prev: np.ndarray, curr: np.ndarray, pts: np.ndarray, mask: np.ndarray,
    settings: RigBeltSettings,
) -> tuple[np.ndarray, np.ndarray]:
    """Track corners from ``prev`` to ``curr``: from no motion and from each phase
    correlation peak, keeping per corner the track with the smallest backward error.

    Returns:
        ``(positions, ok)`` in ``curr``.
    """
    best = np.full((len(pts), 2), np.nan)
    best_err = np.full(len(pts), np.inf)
    for shift in [np.zeros(2), *shift_candidates_px(prev, curr, mask)]:
        q, ok, err = _lk(prev, curr, pts, pts + shift, settings, levels=2)
        err = np.where(ok, err, np.inf)
        better = err < best_err
        best[better], best_err[better] = q[better], err[better]
    return best, np.isfinite(best_err)


# ------------------------------------------------------------------------------ geometry
def rectified_to_left_rays(rig: StereoRig, uv: np.ndarray) -> np.ndarray:
    """Rays ``(N, 3)`` in the LEFT camera frame through rectified left pixels (z = 1)."""
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    K = rig.P1[:, :3]
    rays = np.linalg.solve(K, np.column_stack([uv, np.ones(len(uv))]).T).T @ rig.R1
    return rays / rays[:, 2:3]


def rectified_to_left_points(rig: StereoRig, uv: np.ndarray, disparity_px: np.ndarray
                             ) -> np.ndarray:
    """Triangulate rectified left pixels with their disparities: ``(N, 3)`` mm, LEFT camera."""
    cx_offset = float(rig.P1[0, 2] - rig.P2[0, 2])
    z_rect = rig.focal_px * rig.baseline_mm / (np.asarray(disparity_px, float) - cx_offset)
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    K = rig.P1[:, :3]
    rays_rect = np.linalg.solve(K, np.column_stack([uv, np.ones(len(uv))]).T).T
    return (rays_rect * z_rect[:, None]) @ rig.R1


def common_translation_inliers(displacement_mm: np.ndarray, *, spread: float = 4.0,
                               floor_mm: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Points whose 3D displacement is the common one (the median), within ``spread``
    robust standard deviations per axis (at least ``floor_mm``).

    Returns:
        ``(translation_mm (3,), inlier mask)``.
    """
    D = np.asarray(displacement_mm, np.float64).reshape(-1, 3)
    if len(D) == 0:
        return np.zeros(3), np.zeros(0, bool)
    med = np.median(D, axis=0)
    sigma = 1.4826 * np.median(np.abs(D - med), axis=0)
    tol = np.maximum(spread * sigma, floor_mm)
    ok = np.all(np.abs(D - med) <= tol, axis=1)
    return (D[ok].mean(0) if ok.any() else med), ok


def robust_mean(values: np.ndarray, *, spread: float = 3.0) -> np.ndarray:
    """Mean of ``(N, k)`` vectors within ``spread`` robust standard deviations (1.4826 median
    absolute deviations, per component) of their median: tracks that straddle an edge or an
    object's foot do not pull the mean."""
    X = np.asarray(values, np.float64)
    med = np.median(X, axis=0)
    dev = np.abs(X - med)
    sigma = 1.4826 * np.median(dev, axis=0)
    ok = np.all(dev <= spread * np.maximum(sigma, 1e-12), axis=1)
    return X[ok].mean(0) if ok.any() else med


def _plane_lsq(u: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
    A = np.column_stack([u, v, np.ones_like(u)])
    return np.linalg.lstsq(A, d, rcond=None)[0]


def fit_disparity_plane(
    uv: np.ndarray, disparity_px: np.ndarray, *, threshold_px: float = 1.0,
    min_band_px: float = 0.15, iterations: int = 400, seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Dominant plane ``d = a u + b v + c`` of rectified disparities.

    RANSAC with a ``threshold_px`` band, then least squares on the inliers, three times
    re-selecting the inliers within 3 robust standard deviations of the residuals (at least
    ``min_band_px``, at most ``threshold_px``).

    Returns:
        ``((a, b, c), inlier mask)``.

    Raises:
        InputError: fewer than three points.
    """
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    d = np.asarray(disparity_px, np.float64).ravel()
    n = len(d)
    if n < 3:
        raise InputError(f"{n} belt point(s): too few for a plane")
    u, v = uv[:, 0], uv[:, 1]
    rng = np.random.default_rng(seed)
    best, best_count = None, -1
    A = np.column_stack([u, v, np.ones(n)])
    for _ in range(iterations):
        idx = rng.choice(n, 3, replace=False)
        try:
            coef = np.linalg.solve(A[idx], d[idx])
        except np.linalg.LinAlgError:
            continue
        count = int(np.count_nonzero(np.abs(A @ coef - d) < threshold_px))
        if count > best_count:
            best, best_count = coef, count
    if best is None:
        raise InputError("the belt points are collinear: no plane")
    inl = np.abs(A @ best - d) < threshold_px
    coef = _plane_lsq(u[inl], v[inl], d[inl])
    for _ in range(3):
        r = A @ coef - d
        sigma = 1.4826 * float(np.median(np.abs(r[inl])))
        band = min(max(3.0 * sigma, min_band_px), threshold_px)
        inl = np.abs(r) < band
        if inl.sum() < 3:
            raise InputError("no plane: the belt points do not agree on one")
        coef = _plane_lsq(u[inl], v[inl], d[inl])
    return coef, inl


def plane_from_disparity_plane(rig: StereoRig, coef: np.ndarray) -> tuple[np.ndarray, float]:
    """The 3D plane of a rectified disparity plane ``d = a u + b v + c``.

    With ``d - (cx1 - cx2) = f B / Z`` and ``u = f X / Z + cx``, ``v = f Y / Z + cy`` the
    plane is ``(a f, b f, a cx + b cy + c - (cx1 - cx2)) . X = f B`` in the rectified frame.

    Returns:
        ``(normal (3,), distance_mm)`` in the LEFT camera frame, normal pointing away from it.
    """
    a, b, c = (float(x) for x in coef)
    f = rig.focal_px
    cx, cy = float(rig.P1[0, 2]), float(rig.P1[1, 2])
    cx_offset = float(rig.P1[0, 2] - rig.P2[0, 2])
    m = np.array([a * f, b * f, a * cx + b * cy + c - cx_offset])
    norm = float(np.linalg.norm(m))
    if not norm > 0:
        raise InputError("degenerate disparity plane")
    n_rect = m / norm
    distance = f * rig.baseline_mm / norm
    normal = rig.R1.T @ n_rect
    if distance < 0:
        normal, distance = -normal, -distance
    return normal, float(distance)


def intersect_plane(rays: np.ndarray, normal: np.ndarray, distance_mm: float) -> np.ndarray:
    """Points ``(N, 3)`` where rays from the camera centre meet the plane ``n . p = Z_b``."""
    rays = np.asarray(rays, np.float64).reshape(-1, 3)
    return rays * (distance_mm / (rays @ normal))[:, None]


def belt_rows(v_px: np.ndarray, height_px: int, *, bin_px: int = 4,
              min_fraction: float = 0.2) -> tuple[int, int] | None:
    """The rows of the aligned image that the belt points cover.

    Rows are binned; bins holding at least ``min_fraction`` of the median occupied bin are
    belt; the longest run of belt bins gives ``(top, bottom)`` (inclusive).
    """
    v = np.asarray(v_px, float)
    v = v[np.isfinite(v) & (v >= 0) & (v < height_px)]
    if v.size == 0:
        return None
    counts = np.bincount((v // bin_px).astype(int), minlength=math.ceil(height_px / bin_px))
    counts = np.convolve(counts, np.ones(3) / 3, mode="same")  # a thin gap is no belt edge
    occupied = counts[counts > 0]
    belt = counts >= min_fraction * float(np.median(occupied))
    f = np.concatenate([[False], belt, [False]]).astype(np.int8)
    starts, ends = np.flatnonzero(np.diff(f) == 1), np.flatnonzero(np.diff(f) == -1)
    k = int(np.argmax(ends - starts))
    top = int(starts[k] * bin_px)
    bottom = int(min(ends[k] * bin_px - 1, height_px - 1))
    # refine the ends to the outermost points inside the run
    inside = v[(v >= top) & (v <= bottom)]
    return math.floor(inside.min()), math.ceil(inside.max())


def roi_from_belt_points(geometry: BeltGeometry, points_cam_mm: np.ndarray,
                         *, margin_mm: float = 10.0) -> Roi:
    """ROI of the aligned image: the rows the belt points cover (``margin_mm`` inside), the
    widest run of columns valid in all of them."""
    al = geometry.camera_point_to_aligned(points_cam_mm)
    rows = belt_rows(al[:, 1], geometry.aligned_height)
    if rows is None:
        return geometry.roi
    margin = round(margin_mm * geometry.px_per_mm)
    top, bottom = rows[0] + margin, rows[1] - margin
    if bottom <= top:
        return geometry.roi
    valid = FrameAligner(geometry).valid_mask
    x, y, w, h = largest_rectangle(valid[top:bottom + 1])
    if w == 0 or h == 0:
        return geometry.roi
    return x, y + top, w, h


# ------------------------------------------------------------------------------ estimation
@dataclass
class _Sample:
    """What one frame pair gave: belt corners at both frames."""

    uv0: np.ndarray  # (N, 2) rectified left, frame k
    uv1: np.ndarray  # (N, 2) rectified left, frame k + gap
    d0: np.ndarray  # (N,) disparities at frame k
    d1: np.ndarray  # (N,) disparities at frame k + gap
    dt_s: float
    frames: int


def _inside(mask: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Whether pixels ``(N, 2)`` (NaN allowed) fall on ``mask``."""
    h, w = mask.shape
    u = np.nan_to_num(np.round(uv[:, 0]), nan=-1).astype(int)
    v = np.nan_to_num(np.round(uv[:, 1]), nan=-1).astype(int)
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    ok[ok] = mask[v[ok], u[ok]]
    return ok


def _sample_belt_corners(rig: StereoRig, first: FramePair, second: FramePair,
                         valid: tuple[np.ndarray, np.ndarray], max_disparity_px: int,
                         settings: RigBeltSettings) -> tuple[_Sample, dict]:
    l0, r0 = rectified_gray(rig, first)
    l1, r1 = rectified_gray(rig, second)
    pts = find_corners(l0, valid[0], settings).astype(np.float64)
    stats = {"corners": len(pts)}
    coarse = coarse_disparity_px(l0, r0, max_disparity_px=max_disparity_px)
    ui = np.clip(np.round(pts).astype(int), 0, [l0.shape[1] - 1, l0.shape[0] - 1])
    d0, ok0 = match_along_rows(l0, r0, pts, coarse[ui[:, 1], ui[:, 0]], settings)
    q, okt = track_corners(l0, l1, pts, valid[0], settings)
    moving = okt & (np.linalg.norm(q - pts, axis=1) >= settings.min_motion_px)
    d1, ok1 = match_along_rows(l1, r1, np.where(okt[:, None], q, pts),
                               np.where(okt & ok0, d0, np.nan), settings)
    keep = (ok0 & okt & ok1 & moving & _inside(valid[1], pts - np.column_stack([d0, 0 * d0]))
            & _inside(valid[1], q - np.column_stack([d1, 0 * d1])))
    stats.update(matched=int(ok0.sum()), tracked=int(okt.sum()), moving=int(moving.sum()),
                 static=int((okt & ~moving).sum()), kept=int(keep.sum()))
    return _Sample(pts[keep], q[keep], d0[keep], d1[keep], second.t_s - first.t_s,
                   second.index - first.index), stats


def estimate_from_rig_samples(
    rig: StereoRig,
    samples: Sequence[tuple[FramePair, FramePair]],
    *,
    settings: RigBeltSettings | None = None,
    px_per_mm: float | None = None,
    roi: Roi | None = None,
    time_offset_s: float = 0.0,
    source: str | Path | None = None,
) -> BeltGeometry:
    """Belt geometry of the LEFT camera from sampled frame pairs of the running belt.

    Args:
        rig: the calibrated rig.
        samples: ``(frame k, frame k + gap)`` of both cameras, a handful spread over a clip.
        settings: tuning.
        px_per_mm: aligned scale (default: the left camera's own resolution).
        roi: an explicit ROI ``(x, y, w, h)`` of the aligned image (default: from the belt
            points).
        time_offset_s: the right camera exposes this much later than the left one
            (unsynchronised cameras): the belt moved ``speed * time_offset_s`` in between,
            which biases every disparity. The estimate is repeated with the rig compensated
            for the measured speed and direction
            (:func:`~motionstereo.camera.rig.compensate_time_offset`, as
            ``run-binocular`` does) until ``Z_b`` settles.
        source: named in errors (the clip).

    Returns:
        The geometry, with ``extra``: ``plane_rms_mm`` (belt points' distances from the
        plane), ``disparity_rms_px`` (their disparity residuals), ``tilt_deg`` (belt normal
        from the left optical axis), ``belt_distance_mm``, ``inliers`` (belt points on the
        plane), ``coverage`` (the part of the image they span), ``motion_off_plane_deg``
        (angle of their common 3D motion to the plane), ``points`` (moving points offered to
        the plane fit), ``frames_used`` (samples that gave belt points),
        ``travel_per_frame_mm`` (median over samples), ``speed_mm_s``,
        ``direction_spread_deg`` (the largest angle between a sample's displacement and the
        travel direction), ``time_offset_s`` and ``offset_passes`` (with an offset).

    Raises:
        InputError: naming ``source``: the belt does not move, too few belt points, no plane.
    """
    settings = settings or RigBeltSettings()
    src = str(source) if source is not None else None
    geo = _estimate_once(rig, samples, settings, px_per_mm, roi, src)
    if time_offset_s:
        passes = 0
        while passes < 4:
            passes += 1
            speed = geo.extra["speed_mm_s"]
            if not math.isfinite(speed):
                raise InputError("the frames have no time stamps: the belt speed, needed for "
                                 "the time offset, is unknown", src)
            previous = geo.belt_distance_mm
            effective = compensate_time_offset(rig, geo.belt_direction, speed, time_offset_s)
            geo = _estimate_once(effective, samples, settings, px_per_mm, roi, src)
            if abs(geo.belt_distance_mm / previous - 1) < 3e-4:
                break
        geo.extra.update(time_offset_s=float(time_offset_s), offset_passes=passes)
    return geo


def _estimate_once(rig: StereoRig, samples: Sequence[tuple[FramePair, FramePair]],
                   settings: RigBeltSettings, px_per_mm: float | None, roi: Roi | None,
                   src: str | None) -> BeltGeometry:
    """One estimate of :func:`estimate_from_rig_samples` with the rig as it is."""
    if not samples:
        raise InputError("no frame pairs to measure", src)
    _check_frame_sizes(rig, samples[0][0], src)
    belt, translations = _common_motion(rig, _moving_samples(rig, samples, settings, src), src)
    uv = np.concatenate([np.concatenate([s.uv0, s.uv1]) for s in belt])
    dd = np.concatenate([np.concatenate([s.d0, s.d1]) for s in belt])
    if len(dd) < settings.min_belt_points:
        raise InputError(f"too few belt points: {len(dd)} (at least "
                         f"{settings.min_belt_points} needed)", src)
    plane = _belt_plane(rig, uv, dd, translations, settings, src)
    normal, distance, inl = plane.normal, plane.distance_mm, plane.inliers
    disp_mm, speed = _belt_travel(rig, belt, plane, src)
    D = np.asarray(disp_mm)
    travel_mm = np.linalg.norm(D, axis=1)
    if not np.median(travel_mm) > 0:
        raise InputError("the belt does not move", src)
    direction = D.mean(0) - normal * float(normal @ D.mean(0))
    direction /= np.linalg.norm(direction)
    spread = max(math.degrees(math.acos(float(np.clip(x @ direction / np.linalg.norm(x), -1, 1))))
                 for x in D)
    geo = geometry_from_plane(rig.left, normal, distance, direction, px_per_mm=px_per_mm)
    if roi is not None:
        geo.roi = _clip_roi(tuple(int(x) for x in roi), geo.aligned_size)  # type: ignore[arg-type]
    else:
        geo.roi = roi_from_belt_points(
            geo, intersect_plane(rectified_to_left_rays(rig, uv[inl]), normal, distance),
            margin_mm=settings.roi_margin_mm)
    geo.extra.update(
        plane_rms_mm=plane.plane_rms_mm,
        disparity_rms_px=plane.disparity_rms_px,
        tilt_deg=math.degrees(math.acos(float(np.clip(normal[2], -1, 1)))),
        belt_distance_mm=float(distance),
        inliers=int(inl.sum()),
        coverage=plane.coverage,
        motion_off_plane_deg=plane.motion_off_plane_deg,
        points=len(dd),
        frames_used=len(disp_mm),
        frame_pairs=len(samples),
        travel_per_frame_mm=float(np.median(travel_mm)),
        speed_mm_s=float(np.median(speed)) if speed else float("nan"),
        direction_spread_deg=spread,
    )
    return geo


def _check_frame_sizes(rig: StereoRig, first: FramePair, src: str | None) -> None:
    """Raise unless both frames of ``first`` have the size of the rig's camera on their side.

    Raises:
        InputError: naming ``src``, the side and both sizes.
    """
    for side, cam in (("left", rig.left), ("right", rig.right)):
        h, w = _gray(first.left if side == "left" else first.right).shape
        if (w, h) != tuple(cam.image_size):
            raise InputError(f"{side} frames are {w}x{h} px, the rig's {side} camera is "
                             f"{cam.image_size[0]}x{cam.image_size[1]} px", src)


def _moving_samples(rig: StereoRig, samples: Sequence[tuple[FramePair, FramePair]],
                    settings: RigBeltSettings, src: str | None) -> list[_Sample]:
    """The belt corners of every frame pair that gave at least 10 (matched between the
    cameras at both frames and moving).

    Raises:
        InputError: naming ``src``: no pair gave 10, saying whether the belt stands still or
            what was found (corners, matched, moving).
    """
    valid = _valid_rectified(rig)
    max_disp = int(min(rig.rectified_size[0] // 2, 512))
    kept: list[_Sample] = []
    stats: list[dict] = []
    for first, second in samples:
        s, st = _sample_belt_corners(rig, first, second, valid, max_disp, settings)
        stats.append(st)
        if len(s.d0) >= 10:
            kept.append(s)
    if kept:
        return kept
    moving = sum(st["moving"] for st in stats)
    static = sum(st["static"] for st in stats)
    hint = _PLAIN_BELT_HINT
    if static > 0 and moving < 10:
        raise InputError(
            f"the belt does not move, or shows no texture to follow: all {static} "
            f"corner(s) tracked over {len(samples)} frame pair(s) stand still (give a "
            f"clip of the running belt; {hint})", src)
    raise InputError(
        f"too few belt points: of {sum(st['corners'] for st in stats)} corners in "
        f"{len(samples)} frame pair(s), {sum(st['matched'] for st in stats)} matched "
        f"between the cameras and {moving} moved; {sum(st['kept'] for st in stats)} did "
        f"both, fewer than 10 in every pair (a belt without texture that the video keeps? "
        f"{hint})", src)


def _common_motion(rig: StereoRig, kept: list[_Sample], src: str | None
                   ) -> tuple[list[_Sample], list[np.ndarray]]:
    """Belt points move by one common 3D translation per sample: the points of each sample
    that do (samples with fewer than 10 such are dropped).

    Returns:
        ``(samples with only those points, unit common translation of each)``.

    Raises:
        InputError: naming ``src`` when no sample keeps 10 points.
    """
    belt: list[_Sample] = []
    translations = []
    for s in kept:
        X0 = rectified_to_left_points(rig, s.uv0, s.d0)
        X1 = rectified_to_left_points(rig, s.uv1, s.d1)
        T, ok = common_translation_inliers(X1 - X0)
        if ok.sum() >= 10:
            belt.append(_Sample(s.uv0[ok], s.uv1[ok], s.d0[ok], s.d1[ok], s.dt_s, s.frames))
            translations.append(T / np.linalg.norm(T))
    if not belt:
        raise InputError("too few belt points: the moving points share no common motion", src)
    return belt, translations


@dataclass(frozen=True)
class _BeltPlane:
    """The belt plane fitted to the belt points' disparities (see :func:`_belt_plane`)."""

    inliers: np.ndarray  # (2 N,) bool: the belt points on the plane
    normal: np.ndarray  # (3,) LEFT camera frame, pointing away from it
    distance_mm: float
    motion_off_plane_deg: float
    coverage: float
    plane_rms_mm: float
    disparity_rms_px: float


def _belt_plane(rig: StereoRig, uv: np.ndarray, dd: np.ndarray,
                translations: list[np.ndarray], settings: RigBeltSettings,
                src: str | None) -> _BeltPlane:
    """The dominant plane of the belt points, checked to be the belt.

    Args:
        rig: the rig.
        uv: ``(2 N, 2)`` rectified left positions of the belt points (both frames).
        dd: ``(2 N,)`` their disparities, px.
        translations: unit common 3D motion of each sample.
        settings: the tuning.
        src: named in errors.

    Raises:
        InputError: naming ``src``: no plane, too few points on it, a plane parallel to the
            optical axis, one with many moving points beneath it (an object's face), one
            the common motion leaves, or one the points barely cover.
    """
    try:
        coef, inl = fit_disparity_plane(uv, dd, threshold_px=settings.plane_threshold_px,
                                        min_band_px=settings.min_band_px,
                                        iterations=settings.ransac_iterations,
                                        seed=settings.seed)
    except InputError as exc:
        raise InputError(f"no belt plane found: {exc}", src) from exc
    if inl.sum() < settings.min_belt_points:
        raise InputError(f"no belt plane found: only {int(inl.sum())} of {len(dd)} belt "
                         "points lie on one plane", src)
    _check_nothing_beneath(uv, dd, coef, settings, src)
    normal, distance = plane_from_disparity_plane(rig, coef)
    if normal[2] <= 0.05:
        raise InputError("no belt plane found: the fitted plane is parallel to the optical "
                         "axis", src)
    # the belt moves within its plane: a plane that the common motion leaves is not the belt
    off_plane = math.degrees(math.asin(min(1.0, abs(float(
        normal @ np.mean(translations, axis=0))))))
    if off_plane > settings.max_off_plane_deg:
        raise InputError(f"no belt plane found: the points that move like the belt lie on a "
                         f"plane their motion leaves by {off_plane:.1f} deg (objects, not the "
                         f"belt? {_PLAIN_BELT_HINT})", src)
    lo, hi = np.percentile(uv[inl], [1, 99], axis=0)
    coverage = float(np.prod((hi - lo) / np.asarray(rig.rectified_size, float)))
    if coverage < settings.min_coverage:
        raise InputError(f"no belt plane found: the belt points cover {100 * coverage:.1f} % "
                         f"of the image (at least {100 * settings.min_coverage:.0f} % needed: a "
                         f"belt without texture, only objects? {_PLAIN_BELT_HINT})", src)
    r = np.column_stack([uv, np.ones(len(uv))]) @ coef - dd
    X = rectified_to_left_points(rig, uv[inl], dd[inl])
    return _BeltPlane(inl, normal, distance, off_plane, coverage,
                      plane_rms_mm=float(np.sqrt(np.mean((X @ normal - distance) ** 2))),
                      disparity_rms_px=float(np.sqrt(np.mean(r[inl] ** 2))))


def _check_nothing_beneath(uv: np.ndarray, dd: np.ndarray, coef: np.ndarray,
                           settings: RigBeltSettings, src: str | None) -> None:
    """Raise unless the plane ``coef`` is the lowest surface of the moving points.

    The belt carries everything that moves like it: points farther from the camera than the
    belt are mismatches, a few. A plane with more beneath it is an object's face (a box's
    top, a cylinder's side) found because the belt itself gave no stereo points.

    Raises:
        InputError: naming ``src``, the share of the points beneath and how far.
    """
    below_px = np.column_stack([uv, np.ones(len(uv))]) @ coef - dd  # > 0: farther than it
    beneath = below_px > settings.plane_threshold_px
    share = float(np.mean(beneath))
    if share <= settings.max_beneath_fraction:
        return
    depth_px = float(np.median(below_px[beneath]))
    raise InputError(
        f"no belt plane found: {100 * share:.0f} % of the {len(dd)} points that move like the "
        f"belt lie beneath the plane fitted to them (median {depth_px:.1f} px of disparity; "
        f"at most {100 * settings.max_beneath_fraction:.0f} % allowed): that plane is an "
        f"object's face: the belt itself gave no stereo points, only the objects on it "
        f"({_PLAIN_BELT_HINT})", src)


def _belt_travel(rig: StereoRig, belt: list[_Sample], plane: _BeltPlane, src: str | None
                 ) -> tuple[list[np.ndarray], list[float]]:
    """Travel: the belt points' displacements on the fitted plane (their left rays meet it),
    robustly averaged per sample, of the samples with at least 3 points whose both ends lie
    on the plane.

    Returns:
        ``(displacement per frame mm (3,) of each such sample, speed mm/s of those timed)``.

    Raises:
        InputError: naming ``src`` when no sample has 3 such points.
    """
    disp_mm, speed = [], []
    offset = 0
    inl = plane.inliers
    for s in belt:
        m = len(s.d0)
        on = inl[offset:offset + m] & inl[offset + m:offset + 2 * m]  # both ends on the belt
        offset += 2 * m
        if on.sum() < 3:
            continue
        P0 = intersect_plane(rectified_to_left_rays(rig, s.uv0[on]), plane.normal,
                             plane.distance_mm)
        P1 = intersect_plane(rectified_to_left_rays(rig, s.uv1[on]), plane.normal,
                             plane.distance_mm)
        per_frame = robust_mean(P1 - P0) / s.frames
        disp_mm.append(per_frame)
        if s.dt_s > 0:
            speed.append(float(np.linalg.norm(per_frame)) * s.frames / s.dt_s)
    if not disp_mm:
        raise InputError("too few belt points on the plane to measure the travel", src)
    return disp_mm, speed


def estimate_from_rig_clip(
    clip: str | Path,
    rig: StereoRig,
    *,
    right: str | Path | None = None,
    n_samples: int = 6,
    gap_frames: int = 1,
    timing: FolderTiming | None = None,
    right_timing: FolderTiming | None = None,
    **kwargs: object,
) -> BeltGeometry:
    """Belt geometry of the LEFT camera from a binocular clip of the running belt.

    Args:
        clip: a binocular clip folder (``left.*`` and ``right.*``), or the left clip when
            ``right`` is given.
        rig: the calibrated rig (``rig.yaml``).
        right: the right clip.
        n_samples: frame pairs spread over the clip.
        gap_frames: frames between the two frames of a pair (the belt should move a few
            pixels to a few tens of pixels in between).
        timing: how image folders are timed (see :func:`read_sample_frames`).
        right_timing: the right folder's timing (default: ``timing``).
        **kwargs: keyword tuning of :func:`estimate_from_rig_samples`.

    Returns:
        The geometry (``extra``: see :func:`estimate_from_rig_samples`).

    Raises:
        InputError: naming the clip and the problem.
    """
    if n_samples < 1:
        raise InputError(f"need at least one frame pair, got {n_samples}", "--samples")
    if gap_frames < 1:
        raise InputError(f"must be at least 1, got {gap_frames}", "--gap-frames")
    left_path, right_path = binocular_clip_paths(clip, right)
    samples = read_sample_frames(left_path, right_path, n_samples=n_samples,
                                 gap_frames=gap_frames, timing=timing, right_timing=right_timing)
    return estimate_from_rig_samples(rig, samples, source=clip, **kwargs)  # type: ignore[arg-type]


__all__ = [
    "FramePair",
    "RigBeltSettings",
    "belt_rows",
    "binocular_clip_paths",
    "common_translation_inliers",
    "estimate_from_rig_clip",
    "estimate_from_rig_samples",
    "fit_disparity_plane",
    "plane_from_disparity_plane",
    "read_sample_frames",
    "sample_frame_starts",
]
