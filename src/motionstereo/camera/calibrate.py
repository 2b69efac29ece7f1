"""Camera calibration from a chessboard or ChArUco board, in images or a video.

Steps: read frames (a folder/list of images, or a video decoded with PyAV), detect the board
with sub-pixel corners, for video keep sharp frames with well spread board poses, calibrate
(``cv2.calibrateCameraExtended`` or ``cv2.fisheye.calibrate``), reject outlier views one at a
time and recalibrate, then report per-view errors, image coverage and warnings.

Board conventions: a chessboard is given by its *inner* corners (``9x6``); a ChArUco board by
its *squares* (``5x7``) plus the marker size and dictionary. Object points are in millimetres
on the board plane (z = 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from motionstereo.camera.media import (
    count_video_frames,
    is_video,
    iter_video_gray,
    list_images,
    read_gray,
)
from motionstereo.camera.model import CameraModel, LensModel
from motionstereo.errors import InputError

BoardKind = Literal["chessboard", "charuco"]


# ---------------------------------------------------------------------------------- boards
def parse_board_size(text: str) -> tuple[int, int]:
    """Parse ``"9x6"`` into ``(9, 6)``; raises :class:`InputError` on anything else."""
    parts = str(text).lower().replace("*", "x").split("x")
    try:
        cols, rows = (int(p) for p in parts)
    except ValueError as exc:
        raise InputError(f"board size must look like 9x6, got {text!r}", "--board") from exc
    if cols < 2 or rows < 2:
        raise InputError(f"board needs at least 2x2 corners, got {text!r}", "--board")
    return cols, rows


@dataclass(frozen=True)
class BoardSpec:
    """A calibration target.

    Attributes:
        cols: chessboard inner corners per row (``9`` of ``9x6``); ChArUco squares along x.
        rows: chessboard inner corners per column; ChArUco squares along y.
        square_mm: side of one chessboard square, mm.
        kind: ``"chessboard"`` or ``"charuco"``.
        marker_mm: ChArUco marker side, mm.
        dictionary: ArUco dictionary name for ChArUco (``"DICT_6X6_250"``).
        legacy: ChArUco legacy pattern (OpenCV < 4.6 boards with an even row count).
    """

    cols: int
    rows: int
    square_mm: float
    kind: BoardKind = "chessboard"
    marker_mm: float | None = None
    dictionary: str = "DICT_6X6_250"
    legacy: bool = False

    def __post_init__(self) -> None:
        if not self.square_mm > 0:
            raise InputError(f"square size must be positive, got {self.square_mm}", "--square-mm")
        if self.kind == "charuco":
            if self.marker_mm is None or not 0 < self.marker_mm < self.square_mm:
                raise InputError(
                    "ChArUco needs a marker size between 0 and the square size", "--marker-mm"
                )
            if not hasattr(cv2.aruco, self.dictionary):
                raise InputError(f"unknown ArUco dictionary {self.dictionary!r}", "--dictionary")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """Inner-corner grid ``(cols, rows)``."""
        if self.kind == "charuco":
            return self.cols - 1, self.rows - 1
        return self.cols, self.rows

    def object_points(self) -> np.ndarray:
        """All inner corners on the board plane, ``(N, 3)`` float64 mm, row-major from (0, 0)."""
        c, r = self.pattern_size
        grid = np.mgrid[0:c, 0:r].T.reshape(-1, 2).astype(np.float64)
        obj = np.zeros((c * r, 3))
        obj[:, :2] = grid * self.square_mm
        if self.kind == "charuco":
            obj[:, :2] += self.square_mm  # OpenCV places corner 0 one square in from the edge
        return obj

    def charuco_board(self) -> cv2.aruco.CharucoBoard:
        """The OpenCV board object (ChArUco only)."""
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        board = cv2.aruco.CharucoBoard(
            (self.cols, self.rows), float(self.square_mm), float(self.marker_mm), dictionary
        )
        board.setLegacyPattern(bool(self.legacy))
        return board


@dataclass
class BoardView:
    """One detection of the board.

    Attributes:
        name: file name or ``"frame 123"``.
        image_points: ``(N, 2)`` float64 sub-pixel corners, distorted pixels.
        object_points: ``(N, 3)`` float64 board coordinates, mm.
        ids: ``(N,)`` corner indices into :meth:`BoardSpec.object_points`.
        sharpness: variance of the Laplacian over the board's bounding box (grey levels^2).
    """

    name: str
    image_points: np.ndarray
    object_points: np.ndarray
    ids: np.ndarray
    sharpness: float = float("nan")


_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 0.001)


class BoardDetector:
    """Detects a :class:`BoardSpec` in greyscale images.

    Args:
        board: the target.
        max_subpix_window: largest half-size of the ``cornerSubPix`` window, px.
        window_fraction: the half-size is also limited to this fraction of the smallest
            corner spacing, so that the window never reaches the neighbouring corners (a
            fixed 11 px half-size, as in OpenCV's sample, moves corners of small boards by
            several pixels). ``None``: fixed ``max_subpix_window`` (OpenCV sample behaviour).
        detect_width: images wider than this are searched at reduced size first (speed);
            corners are then refined at full resolution.
    """

    def __init__(
        self,
        board: BoardSpec,
        *,
        max_subpix_window: int = 11,
        window_fraction: float | None = 0.4,
        detect_width: int = 1280,
    ) -> None:
        self.board = board
        self.max_subpix_window = int(max_subpix_window)
        self.window_fraction = window_fraction
        self.detect_width = int(detect_width)
        self._obj = board.object_points()
        self._charuco = (
            cv2.aruco.CharucoDetector(board.charuco_board()) if board.kind == "charuco" else None
        )

    def detect(self, gray: np.ndarray, name: str = "") -> BoardView | None:
        """Find the board; ``None`` when it is not (completely, for a chessboard) visible."""
        if gray.ndim == 3:
            gray = cv2.cvtColor(gray, cv2.COLOR_BGR2GRAY)
        if self._charuco is not None:
            corners, ids, _, _ = self._charuco.detectBoard(gray)
            if ids is None or len(ids) < 6:
                return None
            ids = ids.ravel().astype(np.int64)
            pts = corners.reshape(-1, 2).astype(np.float64)
            obj = self._obj[ids]
            if np.linalg.matrix_rank(obj[:, :2] - obj[:, :2].mean(0), tol=1e-6) < 2:
                return None  # collinear corners
            # the window must stay inside the white gap between the corner and the markers
            pts = self._refine(
                gray,
                pts,
                gap=(self.board.square_mm - self.board.marker_mm) / 2 / self.board.square_mm,
            )
        else:
            pts = self._find_chessboard(gray)
            if pts is None:
                return None
            ids = np.arange(len(pts))
            obj = self._obj
        return BoardView(name, pts, obj.copy(), ids, _sharpness(gray, pts))

    def _find_chessboard(self, gray: np.ndarray) -> np.ndarray | None:
        pattern = self.board.pattern_size
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        h, w = gray.shape
        scale = min(1.0, self.detect_width / w)
        small = (
            gray
            if scale == 1.0
            else cv2.resize(
                gray, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA
            )
        )
        ok, corners = cv2.findChessboardCorners(small, pattern, flags=flags)
        if not ok:
            ok, corners = cv2.findChessboardCornersSB(small, pattern, flags=cv2.CALIB_CB_EXHAUSTIVE)
            if not ok:
                return None
        pts = corners.reshape(-1, 2).astype(np.float64)
        if scale != 1.0:
            pts = (pts + 0.5) / scale - 0.5
        return self._refine(gray, pts)

    def _refine(self, gray: np.ndarray, pts: np.ndarray, gap: float | None = None) -> np.ndarray:
        win = self.max_subpix_window
        if self.window_fraction is not None:
            pattern = self.board.pattern_size if self._charuco is None else None
            fraction = self.window_fraction if gap is None else min(self.window_fraction, gap)
            limit = math.floor(fraction * _min_spacing(pts, pattern))
            win = int(max(2, min(win, limit)))
        c = pts.astype(np.float32).reshape(-1, 1, 2)
        c = cv2.cornerSubPix(gray, c, (win, win), (-1, -1), _SUBPIX_CRITERIA)
        return c.reshape(-1, 2).astype(np.float64)


def _min_spacing(pts: np.ndarray, pattern: tuple[int, int] | None) -> float:
    if pattern is not None:
        c, r = pattern
        g = pts.reshape(r, c, 2)
        dx = np.linalg.norm(np.diff(g, axis=1), axis=2).min() if c > 1 else np.inf
        dy = np.linalg.norm(np.diff(g, axis=0), axis=2).min() if r > 1 else np.inf
        return float(min(dx, dy))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    d[d == 0] = np.inf
    return float(d.min())


def _sharpness(gray: np.ndarray, pts: np.ndarray) -> float:
    x0, y0 = np.floor(pts.min(0)).astype(int)
    x1, y1 = np.ceil(pts.max(0)).astype(int)
    h, w = gray.shape
    roi = gray[max(0, y0) : min(h, y1 + 1), max(0, x0) : min(w, x1 + 1)]
    if roi.size < 9:
        return 0.0
    return float(cv2.Laplacian(roi, cv2.CV_64F).var())


# ---------------------------------------------------------------------------------- input
def collect_views(
    source: str | Path | Sequence[str | Path],
    board: BoardSpec,
    *,
    max_views: int = 40,
    max_candidates: int = 300,
    min_sharpness_ratio: float = 0.5,
    pattern: str | None = None,
    detector: BoardDetector | None = None,
) -> tuple[list[BoardView], tuple[int, int], int]:
    """Detect the board in every image, or in a well-chosen subset of a video's frames.

    Args:
        source: a folder, glob or list of images, or a video file.
        board: the target.
        max_views: for video, how many views to keep (sharp and with spread-out poses);
            image folders keep every detection.
        max_candidates: for video, at most this many frames (evenly spaced) are searched.
        min_sharpness_ratio: for video, frames whose board sharpness is below this fraction
            of the median are dropped as motion-blurred.
        pattern: glob inside a folder (``"left*.jpg"``).
        detector: a configured detector (default: ``BoardDetector(board)``).

    Returns:
        ``(views, image_size, frames_searched)`` with ``image_size = (width, height)``.

    Raises:
        InputError: no readable input, mixed image sizes, or no detection at all.
    """
    det = detector or BoardDetector(board)
    views: list[BoardView] = []
    size: tuple[int, int] | None = None
    searched = 0
    video = not isinstance(source, (list, tuple)) and is_video(source)  # type: ignore[arg-type]
    if video:
        total = count_video_frames(source)  # type: ignore[arg-type]
        step = max(1, math.ceil(total / max_candidates)) if total else 1
        for idx, gray in iter_video_gray(source, step=step):  # type: ignore[arg-type]
            size = size or (gray.shape[1], gray.shape[0])
            searched += 1
            view = det.detect(gray, f"frame {idx}")
            if view is not None:
                views.append(view)
            if searched >= max_candidates * 2:
                break
        if views:
            views = select_views(
                views, size, max_views=max_views, min_sharpness_ratio=min_sharpness_ratio
            )
    else:
        for f in list_images(source, pattern=pattern):  # type: ignore[arg-type]
            gray = read_gray(f)
            this = (gray.shape[1], gray.shape[0])
            if size is not None and this != size:
                raise InputError(f"image size {this} differs from the first image's {size}", f)
            size = this
            searched += 1
            view = det.detect(gray, f.name)
            if view is not None:
                views.append(view)
    if size is None:
        raise InputError("no frames could be read", str(source))
    if not views:
        raise InputError(
            f"board {board.kind} {board.cols}x{board.rows} not found in any of {searched} frames",
            str(source),
        )
    return views, size, searched


def pose_descriptor(view: BoardView, image_size: tuple[int, int]) -> np.ndarray:
    """A small vector describing where and how the board sits in the image.

    Components: board centre (fractions of width/height), board size (square root of the hull
    area over the image area), and the log-ratios of opposite hull side lengths (perspective
    tilt about the two axes), the orientation of the principal axis (as cos 2a, sin 2a).
    """
    w, h = image_size
    pts = view.image_points
    hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    area = max(cv2.contourArea(hull.astype(np.float32)), 1.0)
    centre = pts.mean(0) / (w, h)
    rect = cv2.minAreaRect(pts.astype(np.float32))
    a = math.radians(rect[2])
    # perspective: spread of corner density from one side to the other
    q = (pts - pts.mean(0)) / math.sqrt(area)
    cov = np.cov(q.T)
    evals, evecs = np.linalg.eigh(cov)
    major = evecs[:, 1]
    t = q @ major
    s = q @ np.array([-major[1], major[0]])
    # correlation of position along one axis with spread along the other ~ keystone
    k1 = float(np.mean(t * (s**2 - np.mean(s**2))) / (np.std(t) * np.var(s) + 1e-9))
    k2 = float(np.mean(s * (t**2 - np.mean(t**2))) / (np.std(s) * np.var(t) + 1e-9))
    return np.array(
        [
            centre[0],
            centre[1],
            math.sqrt(area / (w * h)),
            0.5 * math.log(max(evals[1], 1e-9) / max(evals[0], 1e-9)) * 0.25,
            0.25 * math.cos(2 * a),
            0.25 * math.sin(2 * a),
            0.5 * k1,
            0.5 * k2,
        ]
    )


def select_views(
    views: Sequence[BoardView],
    image_size: tuple[int, int],
    *,
    max_views: int = 40,
    min_sharpness_ratio: float = 0.5,
) -> list[BoardView]:
    """Keep sharp views whose board poses are spread out (greedy farthest-point sampling).

    Args:
        views: all detections (in time order for a video).
        image_size: ``(width, height)``.
        max_views: views to keep.
        min_sharpness_ratio: drop views below this fraction of the median sharpness first.

    Returns:
        The chosen views, in their original order.
    """
    views = list(views)
    sharp = np.array([v.sharpness for v in views])
    if np.all(np.isfinite(sharp)) and len(views) > max_views:
        keep = sharp >= min_sharpness_ratio * np.median(sharp)
        views = [v for v, k in zip(views, keep, strict=True) if k]
        sharp = sharp[keep]
    if len(views) <= max_views:
        return views
    desc = np.stack([pose_descriptor(v, image_size) for v in views])
    weight = sharp / sharp.max() if np.all(np.isfinite(sharp)) and sharp.max() > 0 else None
    first = int(np.argmax(sharp)) if weight is not None else 0
    chosen = [first]
    dist = np.linalg.norm(desc - desc[first], axis=1)
    while len(chosen) < max_views:
        score = dist * (0.5 + 0.5 * weight) if weight is not None else dist.copy()
        score[chosen] = -1
        nxt = int(np.argmax(score))
        if score[nxt] <= 0:
            break
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(desc - desc[nxt], axis=1))
    return [views[i] for i in sorted(chosen)]


# ---------------------------------------------------------------------------------- coverage
def coverage(
    views: Sequence[BoardView], image_size: tuple[int, int], *, grid: tuple[int, int] = (16, 12)
) -> tuple[float, np.ndarray]:
    """Fraction of the image that the board's outline covered in at least one view.

    Args:
        views: detections.
        image_size: ``(width, height)``.
        grid: cells across and down.

    Returns:
        ``(fraction, counts)`` where ``counts`` is ``(grid_h, grid_w)`` int: how many views'
        board hulls cover each cell centre.
    """
    gw, gh = grid
    w, h = image_size
    counts = np.zeros((gh, gw), dtype=np.int32)
    cx = (np.arange(gw) + 0.5) * w / gw
    cy = (np.arange(gh) + 0.5) * h / gh
    centres = np.stack(np.meshgrid(cx, cy), axis=-1).reshape(-1, 2)
    for v in views:
        hull = cv2.convexHull(v.image_points.astype(np.float32))
        inside = np.array(
            [cv2.pointPolygonTest(hull, (float(x), float(y)), False) >= 0 for x, y in centres]
        )
        counts += inside.reshape(gh, gw)
    return float(np.mean(counts > 0)), counts


def coverage_image(
    views: Sequence[BoardView],
    image_size: tuple[int, int],
    *,
    rejected: Sequence[BoardView] = (),
    max_width: int = 960,
) -> np.ndarray:
    """A picture of the coverage: every view's board outline and corners on the image frame.

    Args:
        views: used views (outlines green, corners shaded by how many views cover a cell).
        image_size: ``(width, height)``.
        rejected: views drawn in red.
        max_width: the picture is scaled down to at most this width.

    Returns:
        ``(h, w, 3)`` uint8 BGR image.
    """
    w, h = image_size
    s = min(1.0, max_width / w)
    out_w, out_h = max(1, round(w * s)), max(1, round(h * s))
    heat = np.zeros((out_h, out_w), np.float32)
    for v in views:
        mask = np.zeros_like(heat, dtype=np.uint8)
        hull = cv2.convexHull((v.image_points * s).astype(np.float32)).astype(np.int32)
        cv2.fillConvexPoly(mask, hull, 1)
        heat += mask
    peak = max(float(heat.max()), 1.0)
    img = np.full((out_h, out_w, 3), 40, np.uint8)
    img[..., 1] = np.clip(40 + 180 * heat / peak, 0, 255).astype(np.uint8)
    for v in views:
        hull = cv2.convexHull((v.image_points * s).astype(np.float32)).astype(np.int32)
        cv2.polylines(img, [hull], True, (200, 255, 200), 1, cv2.LINE_AA)
        for x, y in v.image_points * s:
            cv2.circle(img, (round(x), round(y)), 1, (255, 255, 255), -1)
    for v in rejected:
        hull = cv2.convexHull((v.image_points * s).astype(np.float32)).astype(np.int32)
        cv2.polylines(img, [hull], True, (0, 0, 255), 2, cv2.LINE_AA)
    return img


def corners_reached(
    views: Sequence[BoardView], image_size: tuple[int, int], *, corner_fraction: float = 0.15
) -> dict[str, bool]:
    """Whether any board corner was detected in each image corner region.

    Args:
        views: detections.
        image_size: ``(width, height)``.
        corner_fraction: a corner region spans this fraction of the width and the height.

    Returns:
        ``{"top-left": bool, "top-right": ..., "bottom-left": ..., "bottom-right": ...}``.
    """
    w, h = image_size
    pts = np.concatenate([v.image_points for v in views]) if views else np.zeros((0, 2))
    fx, fy = corner_fraction * w, corner_fraction * h
    left, right = pts[:, 0] < fx, pts[:, 0] > w - 1 - fx
    top, bottom = pts[:, 1] < fy, pts[:, 1] > h - 1 - fy
    return {
        "top-left": bool(np.any(top & left)),
        "top-right": bool(np.any(top & right)),
        "bottom-left": bool(np.any(bottom & left)),
        "bottom-right": bool(np.any(bottom & right)),
    }


# ---------------------------------------------------------------------------------- calibration
@dataclass
class CalibrationResult:
    """Outcome of :func:`calibrate_views`.

    Attributes:
        camera: the calibrated model (``rms_px`` set).
        views: the views used in the final calibration.
        per_view_rms_px: ``(len(views),)`` reprojection RMS of each used view, px.
        rvecs: ``(len(views), 3)`` board-to-camera rotation vectors.
        tvecs: ``(len(views), 3)`` board-to-camera translations, mm.
        rejected: ``(name, rms_px)`` of views dropped as outliers, in rejection order.
        coverage: fraction of the image covered by the board outline in some used view.
        coverage_counts: ``(gh, gw)`` views covering each coverage cell.
        corners_reached: per image corner, whether the board got there.
        warnings: human-readable warnings.
        frames_searched: frames read from the input (0 when views were passed directly).
        rejected_views: the rejected views themselves.
    """

    camera: CameraModel
    views: list[BoardView]
    per_view_rms_px: np.ndarray
    rvecs: np.ndarray
    tvecs: np.ndarray
    rejected: list[tuple[str, float]] = field(default_factory=list)
    coverage: float = 0.0
    coverage_counts: np.ndarray | None = None
    corners_reached: dict[str, bool] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    frames_searched: int = 0
    rejected_views: list[BoardView] = field(default_factory=list)

    def coverage_image(self, *, max_width: int = 960) -> np.ndarray:
        """The coverage figure (see :func:`coverage_image`), BGR uint8."""
        return coverage_image(
            self.views, self.camera.image_size, rejected=self.rejected_views, max_width=max_width
        )

    @property
    def rms_px(self) -> float:
        """Overall reprojection RMS of the used views, px."""
        return float(self.camera.rms_px) if self.camera.rms_px is not None else float("nan")

    def report(self) -> str:
        """Multi-line text: camera, per-view errors, rejected views, coverage, warnings."""
        cam = self.camera
        fx, fy = cam.focal_px
        cx, cy = cam.principal_point_px
        lines = [
            f"model {cam.model}  size {cam.width}x{cam.height}  views {len(self.views)}"
            f"  RMS {self.rms_px:.4f} px",
            f"fx {fx:.3f}  fy {fy:.3f}  cx {cx:.3f}  cy {cy:.3f}",
            "dist " + " ".join(f"{d:.6g}" for d in cam.dist_coeffs),
            "per-view RMS (px):",
        ]
        lines += [
            f"  {v.name:<24s} {e:.4f}"
            for v, e in zip(self.views, self.per_view_rms_px, strict=True)
        ]
        for name, err in self.rejected:
            lines.append(f"  {name:<24s} {err:.4f}  rejected (outlier)")
        reached = ", ".join(k for k, v in self.corners_reached.items() if v) or "none"
        lines.append(
            f"coverage {100 * self.coverage:.1f} % of the image; corners reached: {reached}"
        )
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


@dataclass(frozen=True)
class OutlierRule:
    """When :func:`calibrate_views` drops a view as an outlier.

    A view is an outlier when its RMS exceeds both ``factor`` times the median view RMS and
    ``floor_px``; the worst such view is dropped and the camera recalibrated until none is
    left, or ``max_rejections`` views were dropped.

    Attributes:
        factor: times the median view RMS.
        floor_px: an RMS at or under this is never an outlier, px.
        max_rejections: at most this many views are dropped (None: a third of them; 0: none).
    """

    factor: float = 4.0
    floor_px: float = 1.5
    max_rejections: int | None = None


def calibrate_views(
    views: Sequence[BoardView],
    image_size: tuple[int, int],
    *,
    model: LensModel = "pinhole",
    fix_aspect_ratio: bool = False,
    zero_tangent: bool = False,
    fix_k3: bool = False,
    rational: bool = False,
    fix_principal_point: bool = False,
    outliers: OutlierRule | None = None,
    min_views: int = 4,
    corner_fraction: float = 0.15,
    initial: CameraModel | None = None,
) -> CalibrationResult:
    """Calibrate from board views, rejecting outlier views one at a time.

    The worst view that is an outlier by ``outliers`` is dropped and the camera recalibrated
    until none is left (or ``outliers.max_rejections`` views were dropped, or ``min_views``
    remain).

    Args:
        views: detections (at least ``min_views``).
        image_size: ``(width, height)``.
        model: ``"pinhole"`` (k1 k2 p1 p2 k3, or 8 with ``rational``) or ``"fisheye"``.
        fix_aspect_ratio: pinhole: keep fx/fy (1 unless ``initial`` says otherwise).
        zero_tangent: pinhole: p1 = p2 = 0.
        fix_k3: pinhole: k3 = 0.
        rational: pinhole: the rational model k4 k5 k6 as well.
        fix_principal_point: keep the principal point at the image centre (or ``initial``).
        outliers: which views are dropped (default: :class:`OutlierRule`'s defaults).
        min_views: fewest views to calibrate from.
        corner_fraction: size of the image-corner regions checked for board coverage.
        initial: starting intrinsics (used as a guess).

    Returns:
        A :class:`CalibrationResult`.

    Raises:
        InputError: too few views, or OpenCV could not calibrate.
    """
    views = list(views)
    if len(views) < min_views:
        raise InputError(f"calibration needs at least {min_views} board views, got {len(views)}")
    outliers = outliers or OutlierRule()
    max_rejections = (len(views) // 3 if outliers.max_rejections is None
                      else outliers.max_rejections)
    rejected: list[tuple[str, float]] = []
    rejected_views: list[BoardView] = []
    while True:
        cam, rvecs, tvecs, errs = _calibrate_once(
            views,
            image_size,
            model=model,
            fix_aspect_ratio=fix_aspect_ratio,
            zero_tangent=zero_tangent,
            fix_k3=fix_k3,
            rational=rational,
            fix_principal_point=fix_principal_point,
            initial=initial,
        )
        worst = int(np.argmax(errs))
        limit = max(outliers.factor * float(np.median(errs)), outliers.floor_px)
        if errs[worst] <= limit or len(rejected) >= max_rejections or len(views) <= min_views:
            break
        rejected.append((views[worst].name, float(errs[worst])))
        rejected_views.append(views.pop(worst))
    cov, counts = coverage(views, image_size)
    reached = corners_reached(views, image_size, corner_fraction=corner_fraction)
    return CalibrationResult(
        camera=cam,
        views=views,
        per_view_rms_px=errs,
        rvecs=rvecs,
        tvecs=tvecs,
        rejected=rejected,
        coverage=cov,
        coverage_counts=counts,
        corners_reached=reached,
        warnings=_calibration_warnings(cam, len(views), cov, reached, len(rejected)),
        rejected_views=rejected_views,
    )


def _calibration_warnings(cam: CameraModel, n_views: int, cov: float,
                          reached: dict[str, bool], n_rejected: int) -> list[str]:
    """What a user should know about a calibration: corners the board never reached, little
    coverage, few views, a high RMS, rejected views.

    Args:
        cam: the calibrated camera (``rms_px`` set).
        n_views: the views used.
        cov: the fraction of the image the board covered.
        reached: per image corner, whether the board got there.
        n_rejected: the views dropped as outliers.

    Returns:
        The warnings, in that order (empty: none).
    """
    warnings: list[str] = []
    missing = [k for k, v in reached.items() if not v]
    if missing:
        warnings.append(
            "the board never reached the image corner(s) "
            + ", ".join(missing)
            + ": distortion there is extrapolated; add views with the board in the corners"
        )
    if cov < 0.5:
        warnings.append(f"the board covered only {100 * cov:.0f} % of the image")
    if n_views < 10:
        warnings.append(f"only {n_views} views were used; 15 or more are recommended")
    if cam.rms_px is not None and cam.rms_px > 1.0:
        warnings.append(f"high reprojection RMS {cam.rms_px:.2f} px (blur, wrong board size?)")
    if n_rejected:
        warnings.append(f"{n_rejected} outlier view(s) rejected")
    return warnings


def _calibrate_once(
    views: Sequence[BoardView],
    image_size: tuple[int, int],
    *,
    model: LensModel,
    fix_aspect_ratio: bool,
    zero_tangent: bool,
    fix_k3: bool,
    rational: bool,
    fix_principal_point: bool,
    initial: CameraModel | None,
) -> tuple[CameraModel, np.ndarray, np.ndarray, np.ndarray]:
    obj = [v.object_points.reshape(-1, 1, 3).astype(np.float64) for v in views]
    img = [v.image_points.reshape(-1, 1, 2).astype(np.float64) for v in views]
    w, h = image_size
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    try:
        if model == "fisheye":
            flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
            if fix_principal_point:
                flags |= cv2.fisheye.CALIB_FIX_PRINCIPAL_POINT
            K0 = np.eye(3)
            D0 = np.zeros((4, 1))
            if initial is not None:
                K0 = initial.camera_matrix.copy()
                D0 = initial.dist_coeffs.reshape(4, 1).copy()
                flags |= cv2.fisheye.CALIB_USE_INTRINSIC_GUESS
            elif fix_principal_point:
                K0 = np.array([[w / 2, 0, (w - 1) / 2], [0, w / 2, (h - 1) / 2], [0, 0, 1]])
                flags |= cv2.fisheye.CALIB_USE_INTRINSIC_GUESS
            _, K, D, rvecs, tvecs = cv2.fisheye.calibrate(
                obj, img, (w, h), K0, D0, flags=flags, criteria=criteria
            )
        else:
            flags = 0
            K0 = np.eye(3)
            D0 = np.zeros(8 if rational else 5)
            if initial is not None:
                K0 = initial.camera_matrix.copy()
                flags |= cv2.CALIB_USE_INTRINSIC_GUESS
            if fix_aspect_ratio:
                flags |= cv2.CALIB_FIX_ASPECT_RATIO
            if zero_tangent:
                flags |= cv2.CALIB_ZERO_TANGENT_DIST
            if fix_k3:
                flags |= cv2.CALIB_FIX_K3
            if rational:
                flags |= cv2.CALIB_RATIONAL_MODEL
            if fix_principal_point:
                flags |= cv2.CALIB_FIX_PRINCIPAL_POINT
            _, K, D, rvecs, tvecs, _, _, _ = cv2.calibrateCameraExtended(
                obj, img, (w, h), K0, D0, flags=flags, criteria=criteria
            )
    except cv2.error as exc:
        raise InputError(f"OpenCV calibration failed: {exc.msg.strip()}") from exc
    rvecs = np.asarray(rvecs, dtype=np.float64).reshape(-1, 3)
    tvecs = np.asarray(tvecs, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(D, dtype=np.float64).ravel()
    if model != "fisheye":
        d = d[: (8 if rational else 5)]
    cam0 = CameraModel(K, d, (w, h), model)
    sq = []
    errs = np.empty(len(views))
    for i, v in enumerate(views):
        proj = project_board(cam0, v.object_points, rvecs[i], tvecs[i])
        r2 = np.sum((proj - v.image_points) ** 2, axis=1)
        sq.append(r2)
        errs[i] = math.sqrt(float(np.mean(r2)))
    rms = math.sqrt(float(np.mean(np.concatenate(sq))))
    cam = CameraModel(K, d, (w, h), model, rms)
    return cam, rvecs, tvecs, errs


def project_board(
    camera: CameraModel, object_points: np.ndarray, rvec: np.ndarray, tvec: np.ndarray
) -> np.ndarray:
    """Project board points ``(N, 3)`` with pose ``rvec, tvec`` to distorted pixels ``(N, 2)``."""
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3))
    P = object_points @ R.T + np.asarray(tvec, dtype=np.float64).reshape(1, 3)
    return camera.project(P)


def calibrate_camera(
    source: str | Path | Sequence[str | Path],
    board: BoardSpec,
    *,
    model: LensModel = "pinhole",
    max_views: int = 40,
    pattern: str | None = None,
    **kwargs: object,
) -> CalibrationResult:
    """Calibrate from a folder/list of images or a video file of ``board``.

    Args:
        source: input images or a video.
        board: the target.
        model: ``"pinhole"`` or ``"fisheye"``.
        max_views: views kept from a video.
        pattern: glob inside a folder.
        **kwargs: keyword tuning of :func:`calibrate_views`.

    Returns:
        The :class:`CalibrationResult`, with ``frames_searched`` set.
    """
    views, size, searched = collect_views(source, board, max_views=max_views, pattern=pattern)
    result = calibrate_views(views, size, model=model, **kwargs)  # type: ignore[arg-type]
    result.frames_searched = searched
    return result
