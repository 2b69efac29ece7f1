"""Binocular rig: stereo calibration from paired board views, rectification, Q, baseline.

Rectified images follow the aligned-image conventions of the monocular pipeline, so a
binocular pair goes through the same matcher: rows are epipolar lines, and the pair is
ordered so that disparity ``d = u_left - u_right`` is positive (the left rectified camera
is at ``-baseline`` along x relative to the right one). Depth is
``Z = f * baseline_mm / d`` with ``f`` the rectified focal length (``Q`` gives the same).

``rig.yaml`` (OpenCV FileStorage) holds ``left`` and ``right`` (embedded camera keys),
``R``, ``T`` (right-from-left: ``X_r = R X_l + T``, mm), ``E``, ``F``, ``R1``, ``R2``, ``P1``,
``P2``, ``Q``, ``rectified_width``, ``rectified_height``, ``baseline_mm``, ``rms_px``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from motionstereo.camera.calibrate import (
    BoardDetector,
    BoardSpec,
    BoardView,
    OutlierRule,
    calibrate_views,
)
from motionstereo.camera.formats import (
    open_file_storage,
    read_camera_node,
    read_matrix_node,
    write_camera_node,
)
from motionstereo.camera.media import list_images, read_gray
from motionstereo.camera.model import CameraModel, LensModel
from motionstereo.errors import InputError


@dataclass
class StereoRig:
    """A calibrated, rectified binocular rig.

    Attributes:
        left: left camera intrinsics.
        right: right camera intrinsics.
        R: ``(3, 3)`` rotation right-from-left.
        T: ``(3,)`` translation right-from-left, mm.
        R1: ``(3, 3)`` rectifying rotation of the left camera.
        R2: ``(3, 3)`` rectifying rotation of the right camera.
        P1: ``(3, 4)`` rectified left projection.
        P2: ``(3, 4)`` rectified right projection (``P2[0, 3] = -f * baseline``).
        Q: ``(4, 4)`` disparity-to-depth matrix (``cv2.reprojectImageTo3D``).
        rectified_size: ``(width, height)`` of the rectified images.
        rms_px: stereo reprojection RMS, px (NaN if unknown).
        E: essential matrix; F: fundamental matrix (may be None).
        extra: diagnostics (per-pair errors, epipolar error).
    """

    left: CameraModel
    right: CameraModel
    R: np.ndarray
    T: np.ndarray
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    rectified_size: tuple[int, int]
    rms_px: float = float("nan")
    E: np.ndarray | None = None
    F: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    @property
    def baseline_mm(self) -> float:
        """Distance between the camera centres, mm."""
        return float(np.linalg.norm(self.T))

    @property
    def focal_px(self) -> float:
        """Rectified focal length, px."""
        return float(self.P1[0, 0])

    def rectify_maps(
        self, *, map_type: int = cv2.CV_32FC1
    ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """Remap tables ``((left_x, left_y), (right_x, right_y))`` for ``cv2.remap``."""
        out = []
        for cam, Rr, P in ((self.left, self.R1, self.P1), (self.right, self.R2, self.P2)):
            fn = (
                cv2.fisheye.initUndistortRectifyMap
                if cam.model == "fisheye"
                else (cv2.initUndistortRectifyMap)
            )
            out.append(
                fn(cam.camera_matrix, cam.dist_coeffs, Rr, P[:, :3], self.rectified_size, map_type)
            )
        return out[0], out[1]

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rectify one raw pair (maps are cached on first use)."""
        maps = self.extra.get("_maps")
        if maps is None:
            maps = self.rectify_maps()
            self.extra["_maps"] = maps
        (lx, ly), (rx, ry) = maps
        return (
            cv2.remap(left, lx, ly, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT),
            cv2.remap(right, rx, ry, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT),
        )

    def rectify_points(self, uv: np.ndarray, side: str) -> np.ndarray:
        """Raw distorted pixels ``(N, 2)`` of ``side`` (``"left"``/``"right"``) -> rectified."""
        cam, Rr, P = (
            (self.left, self.R1, self.P1) if side == "left" else (self.right, self.R2, self.P2)
        )
        xy = cam.undistort_normalized(cam.pixels_to_normalized(np.asarray(uv, float)))
        q = np.concatenate([xy, np.ones((len(xy), 1))], axis=1) @ (P[:, :3] @ Rr).T
        return q[:, :2] / q[:, 2:3]

    def depth_from_disparity(self, disparity_px: np.ndarray) -> np.ndarray:
        """Depth ``Z`` (rectified left camera frame, mm) from positive disparity (NaN-safe)."""
        cx_offset = float(self.P1[0, 2] - self.P2[0, 2])
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.focal_px * self.baseline_mm / (np.asarray(disparity_px) - cx_offset)


def rectified_rig(left: CameraModel, right: CameraModel, R: np.ndarray, T: np.ndarray, *,
                  alpha: float = 0.0, extra: dict | None = None) -> StereoRig:
    """A :class:`~motionstereo.camera.rig.StereoRig` from intrinsics and extrinsics.

    Args:
        left, right: :class:`~motionstereo.camera.model.CameraModel` (same image size).
        R: ``(3, 3)`` right-from-left rotation.
        T: ``(3,)`` right-from-left translation, mm (``X_r = R X_l + T``).
        alpha: free scaling of the rectified view (0: valid pixels only).
        extra: kept in ``rig.extra``.
    """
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


def compensate_time_offset(rig: StereoRig, belt_direction_cam: np.ndarray, speed_mm_s: float,
                           time_offset_s: float) -> StereoRig:
    """The rig as seen by the scene when the right camera lags by ``time_offset_s``."""
    if time_offset_s == 0 or speed_mm_s == 0:
        return rig
    m = float(speed_mm_s) * float(time_offset_s) * np.asarray(belt_direction_cam, float)
    T_eff = rig.T + rig.R @ m
    return rectified_rig(rig.left, rig.right, rig.R, T_eff,
                         extra={"time_offset_s": time_offset_s, "T_effective_mm": T_eff.tolist()})


def _pair_views(
    left_views: Sequence[BoardView | None], right_views: Sequence[BoardView | None]
) -> list[tuple[BoardView, BoardView]]:
    pairs = []
    for lv, rv in zip(left_views, right_views, strict=True):
        if lv is None or rv is None:
            continue
        common, li, ri = np.intersect1d(lv.ids, rv.ids, return_indices=True)
        if common.size < 6:
            continue
        pairs.append(
            (
                BoardView(lv.name, lv.image_points[li], lv.object_points[li], common, lv.sharpness),
                BoardView(rv.name, rv.image_points[ri], rv.object_points[ri], common, rv.sharpness),
            )
        )
    return pairs


def calibrate_rig(
    pairs: Sequence[tuple[BoardView, BoardView]],
    image_size: tuple[int, int],
    *,
    model: LensModel = "pinhole",
    left: CameraModel | None = None,
    right: CameraModel | None = None,
    fix_intrinsics: bool = True,
    alpha: float = 0.0,
    same_focal: bool = False,
    **calib_kwargs: object,
) -> StereoRig:
    """Stereo calibration (``cv2.stereoCalibrate``) and rectification (``stereoRectify``).

    Each camera is first calibrated on its own views (unless given), then the relative pose is
    estimated with the intrinsics fixed (``fix_intrinsics``) or refined jointly.

    Args:
        pairs: ``(left_view, right_view)`` with the same corner ids.
        image_size: ``(width, height)`` (both cameras).
        model: lens model of both cameras.
        left: known left intrinsics.
        right: known right intrinsics.
        fix_intrinsics: keep the intrinsics; else refine them in the stereo step.
        alpha: ``stereoRectify`` free scaling (0: only valid pixels, 1: all source pixels).
        same_focal: pinhole joint refinement with ``CALIB_SAME_FOCAL_LENGTH``.
        **calib_kwargs: keyword tuning for the single-camera :func:`calibrate_views`.

    Returns:
        The rig, with ``extra["epipolar_rms_px"]`` and ``extra["epipolar_max_px"]`` (row
        differences of the calibration corners after rectification).
    """
    if len(pairs) < 3:
        raise InputError(f"stereo calibration needs at least 3 paired views, got {len(pairs)}")
    lv = [p[0] for p in pairs]
    rv = [p[1] for p in pairs]
    if left is None:
        left = calibrate_views(lv, image_size, model=model, outliers=_NO_REJECTIONS,
                               **calib_kwargs).camera  # type: ignore[arg-type]
    if right is None:
        right = calibrate_views(rv, image_size, model=model, outliers=_NO_REJECTIONS,
                                **calib_kwargs).camera  # type: ignore[arg-type]
    obj = [v.object_points.reshape(-1, 1, 3).astype(np.float64) for v in lv]
    il = [v.image_points.reshape(-1, 1, 2).astype(np.float64) for v in lv]
    ir = [v.image_points.reshape(-1, 1, 2).astype(np.float64) for v in rv]
    try:
        if model == "fisheye":
            solved = _stereo_fisheye(obj, il, ir, left, right, image_size,
                                     fix_intrinsics=fix_intrinsics, alpha=alpha)
        else:
            solved = _stereo_pinhole(obj, il, ir, left, right, image_size,
                                     fix_intrinsics=fix_intrinsics, alpha=alpha,
                                     same_focal=same_focal)
    except cv2.error as exc:
        raise InputError(f"OpenCV stereo calibration failed: {exc.msg.strip()}") from exc
    rig = _rig_of(solved, left, right, image_size, model)
    if rig.P2[0, 3] > 0:
        rig.extra["warning"] = (
            "the 'left' camera is to the right of the 'right' one: disparities would be "
            "negative; swap the LEFT and RIGHT inputs"
        )
    _record_epipolar_error(rig, pairs)
    return rig


#: each camera of a rig is calibrated on all its views (the pairs share them)
_NO_REJECTIONS = OutlierRule(max_rejections=0)
#: ``cv2.stereoCalibrate``'s stopping rule
_STEREO_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)


@dataclass
class _StereoSolution:
    """What the stereo calibration and rectification found (OpenCV's arrays as returned)."""

    rms: float
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    E: np.ndarray | None
    F: np.ndarray | None
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray


def _stereo_fisheye(obj: list[np.ndarray], il: list[np.ndarray], ir: list[np.ndarray],
                    left: CameraModel, right: CameraModel, image_size: tuple[int, int], *,
                    fix_intrinsics: bool, alpha: float) -> _StereoSolution:
    """``cv2.fisheye.stereoCalibrate`` and ``stereoRectify`` (no E, F).

    Args:
        obj: each view's board points, ``(N, 1, 3)``.
        il, ir: each view's left and right image points, ``(N, 1, 2)``.
        left, right: the cameras' intrinsics (the guess, or kept with ``fix_intrinsics``).
        image_size: ``(width, height)``.
        fix_intrinsics: keep the intrinsics; else refine them.
        alpha: the rectification's balance.

    Returns:
        The solution.
    """
    flags = (
        cv2.fisheye.CALIB_FIX_INTRINSIC
        if fix_intrinsics
        else (
            cv2.fisheye.CALIB_USE_INTRINSIC_GUESS
            | cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC
            | cv2.fisheye.CALIB_FIX_SKEW
        )
    )
    res = cv2.fisheye.stereoCalibrate(
        obj, il, ir, left.camera_matrix, left.dist_coeffs.reshape(4, 1), right.camera_matrix,
        right.dist_coeffs.reshape(4, 1), image_size, flags=flags, criteria=_STEREO_CRITERIA,
    )
    rms, K1, D1, K2, D2, R, T = res[:7]
    R1, R2, P1, P2, Q = cv2.fisheye.stereoRectify(
        K1, D1, K2, D2, image_size, R, T, cv2.CALIB_ZERO_DISPARITY, newImageSize=image_size,
        balance=alpha,
    )
    return _StereoSolution(rms, K1, D1, K2, D2, R, T, None, None, R1, R2, P1, P2, Q)


def _stereo_pinhole(obj: list[np.ndarray], il: list[np.ndarray], ir: list[np.ndarray],
                    left: CameraModel, right: CameraModel, image_size: tuple[int, int], *,
                    fix_intrinsics: bool, alpha: float, same_focal: bool) -> _StereoSolution:
    """``cv2.stereoCalibrate`` and ``stereoRectify`` of pinhole cameras.

    Args:
        obj, il, ir, left, right, image_size, fix_intrinsics, alpha: as in
            :func:`_stereo_fisheye` (``alpha``: the rectification's free scaling).
        same_focal: with ``fix_intrinsics`` false, ``CALIB_SAME_FOCAL_LENGTH``.

    Returns:
        The solution.
    """
    flags = cv2.CALIB_FIX_INTRINSIC if fix_intrinsics else cv2.CALIB_USE_INTRINSIC_GUESS
    if same_focal and not fix_intrinsics:
        flags |= cv2.CALIB_SAME_FOCAL_LENGTH
    rms, K1, D1, K2, D2, R, T, E, F = cv2.stereoCalibrate(
        obj, il, ir, left.camera_matrix, left.dist_coeffs, right.camera_matrix,
        right.dist_coeffs, image_size, flags=flags, criteria=_STEREO_CRITERIA,
    )
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
        K1, D1, K2, D2, image_size, R, T, flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha
    )
    return _StereoSolution(rms, K1, D1, K2, D2, R, T, E, F, R1, R2, P1, P2, Q)


def _rig_of(solved: _StereoSolution, left: CameraModel, right: CameraModel,
            image_size: tuple[int, int], model: LensModel) -> StereoRig:
    """The :class:`StereoRig` of a solution (the cameras keep their own RMS).

    Raises:
        InputError: the cameras are stacked vertically (the baseline runs along the columns).
    """
    T = np.asarray(solved.T, dtype=np.float64).ravel()
    P1, P2 = np.asarray(solved.P1, float), np.asarray(solved.P2, float)
    if abs(P2[1, 3]) > abs(P2[0, 3]):
        raise InputError(
            "the cameras are stacked vertically: rotate both image sets by 90 degrees so "
            "that the baseline runs along the image rows"
        )
    left_cam = CameraModel(solved.K1, np.asarray(solved.D1).ravel(), image_size, model,
                           left.rms_px)
    right_cam = CameraModel(solved.K2, np.asarray(solved.D2).ravel(), image_size, model,
                            right.rms_px)
    return StereoRig(
        left=left_cam,
        right=right_cam,
        R=np.asarray(solved.R, float),
        T=T,
        R1=np.asarray(solved.R1, float),
        R2=np.asarray(solved.R2, float),
        P1=P1,
        P2=P2,
        Q=np.asarray(solved.Q, float),
        rectified_size=tuple(image_size),
        rms_px=float(solved.rms),
        E=None if solved.E is None else np.asarray(solved.E, float),
        F=None if solved.F is None else np.asarray(solved.F, float),
    )


def _record_epipolar_error(rig: StereoRig, pairs: Sequence[tuple[BoardView, BoardView]]
                           ) -> None:
    """``rig.extra``'s ``epipolar_rms_px``/``epipolar_max_px`` (the row differences of the
    calibration corners after rectification) and ``n_pairs``."""
    dy = np.concatenate(
        [
            rig.rectify_points(a.image_points, "left")[:, 1]
            - rig.rectify_points(b.image_points, "right")[:, 1]
            for a, b in pairs
        ]
    )
    rig.extra["epipolar_rms_px"] = float(np.sqrt(np.mean(dy**2)))
    rig.extra["epipolar_max_px"] = float(np.max(np.abs(dy)))
    rig.extra["n_pairs"] = len(pairs)


def calibrate_rig_from_images(
    left_source: str | Path | Sequence[str | Path],
    right_source: str | Path | Sequence[str | Path],
    board: BoardSpec,
    *,
    left_pattern: str | None = None,
    right_pattern: str | None = None,
    **kwargs: object,
) -> StereoRig:
    """Calibrate a rig from two image lists (paired by sorted order).

    Args:
        left_source: left images (folder, glob or list).
        right_source: right images, same count and order.
        board: the target.
        left_pattern: glob inside a left folder.
        right_pattern: glob inside a right folder.
        **kwargs: keyword tuning of :func:`calibrate_rig`.
    """
    lf = list_images(left_source, pattern=left_pattern)
    rf = list_images(right_source, pattern=right_pattern)
    if len(lf) != len(rf):
        raise InputError(f"{len(lf)} left images but {len(rf)} right images", str(right_source))
    det = BoardDetector(board)
    lv, rv = [], []
    size = None
    for a, b in zip(lf, rf, strict=True):
        ga, gb = read_gray(a), read_gray(b)
        for f, g in ((a, ga), (b, gb)):
            this = (g.shape[1], g.shape[0])
            if size is not None and this != size:
                raise InputError(f"image size {this} differs from {size}", f)
            size = this
        lv.append(det.detect(ga, a.name))
        rv.append(det.detect(gb, b.name))
    pairs = _pair_views(lv, rv)
    assert size is not None
    return calibrate_rig(pairs, size, **kwargs)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------- files
def save_rig(rig: StereoRig, path: str | Path) -> Path:
    """Write ``rig.yaml`` (OpenCV FileStorage)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise InputError("cannot open for writing", path)
    for name, cam in (("left", rig.left), ("right", rig.right)):
        fs.startWriteStruct(name, cv2.FileNode_MAP)
        write_camera_node(fs, cam)
        fs.endWriteStruct()
    for key in ("R", "R1", "R2", "P1", "P2", "Q"):
        fs.write(key, getattr(rig, key))
    fs.write("T", rig.T.reshape(3, 1))
    if rig.E is not None:
        fs.write("E", rig.E)
    if rig.F is not None:
        fs.write("F", rig.F)
    fs.write("rectified_width", int(rig.rectified_size[0]))
    fs.write("rectified_height", int(rig.rectified_size[1]))
    fs.write("baseline_mm", rig.baseline_mm)
    if math.isfinite(rig.rms_px):
        fs.write("rms_px", float(rig.rms_px))
    for key in ("epipolar_rms_px", "epipolar_max_px"):
        if key in rig.extra:
            fs.write(key, float(rig.extra[key]))
    fs.release()
    return path


_RIG_MATS = {
    "R": (3, 3),
    "T": (3, 1),
    "R1": (3, 3),
    "R2": (3, 3),
    "P1": (3, 4),
    "P2": (3, 4),
    "Q": (4, 4),
}


def load_rig(path: str | Path) -> StereoRig:
    """Read ``rig.yaml``; raises :class:`InputError` naming the file and the bad key."""
    path = Path(path)
    if not path.is_file():
        raise InputError("rig file not found", path)
    fs = open_file_storage(path)
    try:
        cams = {}
        for name in ("left", "right"):
            node = fs.getNode(name)
            if node.empty() or not node.isMap():
                raise InputError(f"missing key {name!r} (a map of camera keys)", path)
            cams[name] = read_camera_node(node, f"{path} (key {name!r})")
        mats = {}
        for key, shape in _RIG_MATS.items():
            node = fs.getNode(key)
            if node.empty():
                raise InputError(f"missing key {key!r}", path)
            m = read_matrix_node(node, key, path) if node.isMap() else None
            if m is None or m.size != shape[0] * shape[1]:
                raise InputError(f"key {key!r} must be a {shape[0]}x{shape[1]} matrix", path)
            if not np.all(np.isfinite(m)):
                raise InputError(f"key {key!r} has non-finite values", path)
            mats[key] = m.reshape(shape)
        size = []
        for key in ("rectified_width", "rectified_height"):
            node = fs.getNode(key)
            if node.empty():
                raise InputError(f"missing key {key!r}", path)
            if not node.isInt() or node.real() <= 0:
                raise InputError(f"key {key!r} must be a positive integer", path)
            size.append(int(node.real()))
        opt = {}
        for key in ("E", "F"):
            node = fs.getNode(key)
            opt[key] = read_matrix_node(node, key, path) if node.isMap() else None
        rms_node = fs.getNode("rms_px")
        rms = float("nan") if rms_node.empty() else float(rms_node.real())
    finally:
        fs.release()
    return StereoRig(
        left=cams["left"],
        right=cams["right"],
        R=mats["R"],
        T=mats["T"].ravel(),
        R1=mats["R1"],
        R2=mats["R2"],
        P1=mats["P1"],
        P2=mats["P2"],
        Q=mats["Q"],
        rectified_size=(size[0], size[1]),
        rms_px=rms,
        E=opt["E"],
        F=opt["F"],
    )
