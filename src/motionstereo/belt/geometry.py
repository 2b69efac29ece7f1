"""Belt geometry: the homography to the aligned belt image, scale, belt distance, ROI.

The *aligned* image is the view of a virtual pinhole camera at the real camera's centre that
looks straight at the belt plane (optical axis along the plane normal) and is rolled so that
belt travel runs along ``+u``. In it every belt-fixed point moves along one row, one
millimetre on the belt is ``px_per_mm`` pixels, and the virtual focal length is
``f = px_per_mm * belt_distance_mm``.

Frames and symbols (camera frame: X right, Y down, Z forward, mm):

* ``n`` (``belt_normal``): unit normal of the belt plane pointing away from the camera; belt
  points ``p`` satisfy ``n . p = Z_b`` with ``Z_b = belt_distance_mm`` > 0.
* ``d`` (``belt_direction``): unit travel direction, in the plane (``n . d = 0``).
* ``R_v``: rows ``(d, n x d, n)`` - camera frame to virtual (aligned) camera frame.
* ``K_u``: intrinsics of the *undistorted* image (default: the camera's own K).
* ``K_v``: intrinsics of the aligned image: ``[[f, 0, cx], [0, f, cy], [0, 0, 1]]``.
* ``homography = K_v R_v K_u^-1`` maps undistorted pixels to aligned pixels.

``belt.yaml`` is OpenCV FileStorage with ``homography``, ``aligned_width``, ``aligned_height``,
``px_per_mm``, ``belt_distance_mm``, ``roi`` (x, y, w, h in the aligned image), ``camera``
(a path relative to ``belt.yaml``, or the embedded camera keys), and for information
``belt_direction``, ``belt_normal``, ``undistorted_camera_matrix``.

**The camera a belt file was made for.** Heights from a belt geometry used with another
camera (another lens, a recalibration, another mount's image size) are wrong with no other
sign, so ``belt.yaml`` records the camera it was calibrated with: the embedded ``camera``
keys, or, where ``camera`` names a file (which may be overwritten later), a copy of that
camera's size, lens model, K and distortion in ``made_for_camera``.
:attr:`BeltGeometry.calibrated_camera` holds it (it survives ``replace(geo, camera=...)``),
and :func:`check_belt_camera` compares it with the camera given to a command.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from motionstereo.camera.formats import (
    fs_text,
    load_camera,
    open_file_storage,
    read_camera_node,
    read_matrix_node,
    write_camera_node,
)
from motionstereo.camera.model import CameraModel
from motionstereo.errors import InputError
from motionstereo.io.atomic import write_text_atomic

Roi = tuple[int, int, int, int]


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not n > 0:
        raise InputError("zero-length direction vector")
    return v / n


def virtual_rotation(normal: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """``R_v`` with rows ``(d, n x d, n)``; ``n`` is made exactly perpendicular to ``d``.

    The travel direction is kept exactly (it decides whether belt points stay on one row);
    the normal gives way: any small error in it only tilts the virtual view about the
    travel axis, which changes the scale across rows by a second-order amount.

    Args:
        normal: ``(3,)`` belt normal pointing away from the camera.
        direction: ``(3,)`` travel direction (need not be exactly in the plane).

    Returns:
        ``(3, 3)`` proper rotation, camera frame -> aligned virtual camera frame.
    """
    d = _unit(direction)
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    n = _unit(n - d * float(n @ d))
    y = np.cross(n, d)
    return np.stack([d, y, n])


@dataclass
class BeltGeometry:
    """Everything needed to map camera frames to the aligned belt image.

    Attributes:
        camera: the camera intrinsics.
        homography: ``(3, 3)`` undistorted pixel -> aligned pixel.
        aligned_size: ``(width, height)`` of the aligned image, px.
        px_per_mm: aligned pixels per millimetre on the belt plane.
        belt_distance_mm: ``Z_b``, perpendicular distance camera centre -> belt plane.
        roi: ``(x, y, w, h)`` of the belt region in the aligned image.
        belt_direction: ``(3,)`` unit travel direction, camera frame.
        belt_normal: ``(3,)`` unit plane normal (away from the camera), camera frame.
        undistorted_camera_matrix: ``(3, 3)`` K of the undistorted image.
        camera_path: where the camera was read from (written as a reference when saving).
        extra: diagnostics of the estimation (not saved except simple scalars).
        calibrated_camera: the camera the geometry was made for (default: ``camera``);
            differs from ``camera`` when another camera was put in (see
            :func:`check_belt_camera`).
    """

    camera: CameraModel
    homography: np.ndarray
    aligned_size: tuple[int, int]
    px_per_mm: float
    belt_distance_mm: float
    roi: Roi
    belt_direction: np.ndarray
    belt_normal: np.ndarray
    undistorted_camera_matrix: np.ndarray
    camera_path: str | None = None
    extra: dict = field(default_factory=dict)
    calibrated_camera: CameraModel | None = None

    def __post_init__(self) -> None:
        if self.calibrated_camera is None:
            self.calibrated_camera = self.camera
        H = np.asarray(self.homography, dtype=np.float64)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-300:
            raise InputError("homography must be a finite, invertible 3x3")
        self.homography = H / H[2, 2] if abs(H[2, 2]) > 1e-12 else H
        self.aligned_size = (int(self.aligned_size[0]), int(self.aligned_size[1]))
        self.roi = tuple(int(v) for v in self.roi)  # type: ignore[assignment]
        self.undistorted_camera_matrix = np.asarray(self.undistorted_camera_matrix, float)
        self.belt_direction = _unit(self.belt_direction)
        self.belt_normal = _unit(self.belt_normal)

    # ------------------------------------------------------------------ derived
    @property
    def aligned_width(self) -> int:
        """Aligned image width, px."""
        return self.aligned_size[0]

    @property
    def aligned_height(self) -> int:
        """Aligned image height, px."""
        return self.aligned_size[1]

    @property
    def focal_px(self) -> float:
        """Focal length of the aligned virtual camera, ``px_per_mm * belt_distance_mm``."""
        return self.px_per_mm * self.belt_distance_mm

    @property
    def rotation(self) -> np.ndarray:
        """``R_v`` (camera frame -> aligned virtual camera frame), ``(3, 3)``."""
        return virtual_rotation(self.belt_normal, self.belt_direction)

    @property
    def aligned_camera_matrix(self) -> np.ndarray:
        """``K_v`` such that ``homography = K_v R_v K_u^-1`` (from the stored homography)."""
        M = self.homography @ self.undistorted_camera_matrix @ self.rotation.T
        return M / M[2, 2]

    @property
    def normalized_to_aligned(self) -> np.ndarray:
        """``(3, 3)`` ideal normalized camera coordinates -> aligned pixels (``H K_u``)."""
        return self.homography @ self.undistorted_camera_matrix

    def undistorted_to_aligned(self, uv: np.ndarray) -> np.ndarray:
        """Map ``(N, 2)`` undistorted pixels to aligned pixels."""
        return _apply_h(self.homography, uv)

    def aligned_to_undistorted(self, uv: np.ndarray) -> np.ndarray:
        """Map ``(N, 2)`` aligned pixels to undistorted pixels."""
        return _apply_h(np.linalg.inv(self.homography), uv)

    def aligned_to_belt_mm(self, uv: np.ndarray) -> np.ndarray:
        """Aligned pixels ``(N, 2)`` -> belt-plane coordinates ``(N, 2)`` mm.

        ``x`` along travel, ``y = n x d`` across, origin below the camera centre.
        """
        K = self.aligned_camera_matrix
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return (uv - K[:2, 2]) / self.px_per_mm

    def camera_point_to_aligned(self, points_cam_mm: np.ndarray) -> np.ndarray:
        """Camera-frame points ``(N, 3)`` -> aligned pixels ``(N, 2)`` (the virtual projection)."""
        P = np.asarray(points_cam_mm, dtype=np.float64).reshape(-1, 3)
        q = (self.normalized_to_aligned @ P.T).T
        return q[:, :2] / q[:, 2:3]

    def belt_point_to_camera(self, uv_aligned: np.ndarray, height_mm: float = 0.0) -> np.ndarray:
        """Aligned pixels on a plane ``height_mm`` above the belt -> camera-frame points (N, 3)."""
        uv = np.asarray(uv_aligned, dtype=np.float64).reshape(-1, 2)
        Minv = np.linalg.inv(self.normalized_to_aligned)
        rays = (Minv @ np.concatenate([uv, np.ones((len(uv), 1))], axis=1).T).T
        depth = self.belt_distance_mm - height_mm
        return rays * (depth / (rays @ self.belt_normal))[:, None]

    def with_camera_path(self, path: str | Path | None) -> BeltGeometry:
        """A copy that refers to the camera file ``path`` (``None``: embed it when saving)."""
        return replace(self, camera_path=None if path is None else str(path))


def _apply_h(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    q = np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return q[:, :2] / q[:, 2:3]


# ---------------------------------------------------------------------------------- building
def footprint_points(
    camera: CameraModel, *, per_side: int = 64, inset_px: float = 0.5
) -> np.ndarray:
    """Ideal normalized coordinates ``(M, 2)`` of points along the raw image border."""
    w, h = camera.image_size
    t = np.linspace(0.0, 1.0, per_side)
    x0, x1, y0, y1 = inset_px, w - 1 - inset_px, inset_px, h - 1 - inset_px
    border = np.concatenate(
        [
            np.stack([x0 + t * (x1 - x0), np.full_like(t, y0)], 1),
            np.stack([np.full_like(t, x1), y0 + t * (y1 - y0)], 1),
            np.stack([x1 - t * (x1 - x0), np.full_like(t, y1)], 1),
            np.stack([np.full_like(t, x0), y1 - t * (y1 - y0)], 1),
        ]
    )
    xy = camera.undistort_normalized(camera.pixels_to_normalized(border))
    return xy[np.all(np.isfinite(xy), axis=1)]


def default_px_per_mm(camera: CameraModel, normal: np.ndarray, distance_mm: float) -> float:
    """Scale that keeps the camera's own resolution: ``px_per_mm = f / Z_b``.

    The aligned view is then the undistorted camera itself, only rotated to look straight at
    the belt (virtual focal length = the camera's mean focal length ``f``), so the homography
    is the pure rotation ``K R_v K^-1`` up to a shift. At the image centre of a camera tilted
    by ``a`` the original resolution is ``f cos(a) / Z_b`` across the tilt and
    ``f cos(a)^2 / Z_b`` along it, so nothing is lost there (a slight oversampling of
    ``1 / cos(a)``).
    """
    nz = float(_unit(normal)[2])
    if nz <= 0.05:
        raise InputError("the belt plane is (nearly) parallel to the optical axis")
    return float(np.mean(camera.focal_px)) / float(distance_mm)


def geometry_from_plane(
    camera: CameraModel,
    normal: np.ndarray,
    distance_mm: float,
    direction: np.ndarray,
    *,
    px_per_mm: float | None = None,
    extent_mm: tuple[float, float, float, float] | None = None,
    roi: Roi | None = None,
    undistorted_camera_matrix: np.ndarray | None = None,
    max_size_factor: float = 3.0,
    camera_path: str | None = None,
) -> BeltGeometry:
    """Build a :class:`BeltGeometry` from the belt plane and travel direction.

    Args:
        camera: intrinsics.
        normal: ``(3,)`` plane normal, camera frame (flipped to point away from the camera).
        distance_mm: ``Z_b`` > 0.
        direction: ``(3,)`` travel direction, camera frame (projected onto the plane).
        px_per_mm: aligned scale (default :func:`default_px_per_mm`).
        extent_mm: ``(x0, y0, x1, y1)`` belt-plane rectangle (mm, aligned axes, origin below
            the camera) that the aligned image covers; default: all of the belt the camera
            sees, limited to ``max_size_factor`` times the raw image size in each direction.
        roi: ``(x, y, w, h)``; default: the whole aligned image.
        undistorted_camera_matrix: K of the undistorted image (default: ``camera``'s K).
        max_size_factor: see ``extent_mm``.
        camera_path: recorded for saving.

    Returns:
        The geometry.
    """
    n = _unit(normal)
    if distance_mm < 0:
        n, distance_mm = -n, -distance_mm
    if not distance_mm > 0:
        raise InputError(f"belt distance must be positive, got {distance_mm}")
    Ku = camera.camera_matrix if undistorted_camera_matrix is None else undistorted_camera_matrix
    Ku = np.asarray(Ku, dtype=np.float64)
    R = virtual_rotation(n, direction)
    n = R[2]
    s = default_px_per_mm(camera, n, distance_mm) if px_per_mm is None else float(px_per_mm)
    if not s > 0:
        raise InputError(f"px_per_mm must be positive, got {px_per_mm}")
    f = s * distance_mm
    if extent_mm is None:
        xy = footprint_points(camera)
        rays = np.concatenate([xy, np.ones((len(xy), 1))], axis=1) @ R.T
        front = rays[:, 2] > 1e-6
        if not np.any(front):
            raise InputError("the camera does not see the belt plane")
        plane = rays[front, :2] / rays[front, 2:3] * distance_mm  # mm in aligned axes
        centre = np.array([0.0, 0.0, 1.0]) @ R.T
        c_mm = centre[:2] / centre[2] * distance_mm if centre[2] > 1e-6 else np.zeros(2)
        half = max_size_factor * 0.5 * np.array(camera.image_size, dtype=float) / s
        lo = np.maximum(plane.min(0), c_mm - half)
        hi = np.minimum(plane.max(0), c_mm + half)
        if np.any(~front):  # the border crosses the horizon: clip the far side
            far = rays[~front, :2]
            for k in range(2):
                if np.any(far[:, k] < 0):
                    lo[k] = c_mm[k] - half[k]
                if np.any(far[:, k] > 0):
                    hi[k] = c_mm[k] + half[k]
        extent_mm = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    x0, y0, x1, y1 = extent_mm
    u0 = math.floor(x0 * s)
    v0 = math.floor(y0 * s)
    width = max(1, math.ceil(x1 * s) - u0 + 1)
    height = max(1, math.ceil(y1 * s) - v0 + 1)
    Kv = np.array([[f, 0.0, -u0], [0.0, f, -v0], [0.0, 0.0, 1.0]])
    H = Kv @ R @ np.linalg.inv(Ku)
    return BeltGeometry(
        camera=camera,
        homography=H,
        aligned_size=(width, height),
        px_per_mm=s,
        belt_distance_mm=float(distance_mm),
        roi=(0, 0, width, height) if roi is None else roi,
        belt_direction=R[0],
        belt_normal=n,
        undistorted_camera_matrix=Ku,
        camera_path=camera_path,
    )


def _ideal_normalized(camera: CameraModel, uv: np.ndarray) -> np.ndarray:
    return camera.undistort_normalized(camera.pixels_to_normalized(np.asarray(uv, float)))


def geometry_from_belt_corners(
    camera: CameraModel,
    corners_px: np.ndarray,
    belt_width_mm: float,
    *,
    px_per_mm: float | None = None,
    crop_to_corners: bool = False,
    camera_path: str | None = None,
) -> BeltGeometry:
    """Belt geometry from four belt corners clicked in a raw frame and the belt width.

    The corners must span a rectangle on the belt: ``c0 -> c1`` along one belt edge in the
    direction of travel, ``c2`` across the belt from ``c1`` and ``c3`` across from ``c0``
    (so ``c1 -> c2`` and ``c0 -> c3`` cross the belt, ``belt_width_mm`` long).

    Args:
        camera: intrinsics.
        corners_px: ``(4, 2)`` raw (distorted) pixels.
        belt_width_mm: belt width, mm.
        px_per_mm: aligned scale (default: :func:`default_px_per_mm`).
        crop_to_corners: the aligned image covers just the rectangle (else all of the
            visible belt plane); either way the ROI is the rectangle's rows and columns.
        camera_path: recorded for saving.

    Returns:
        The geometry, with ``extra["rectangle_length_mm"]`` and ``extra["orthogonality_deg"]``
        (deviation of the two recovered belt axes from 90 degrees: large = corners not a
        rectangle, or wrong intrinsics).
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(-1, 2)
    if c.shape != (4, 2) or not np.all(np.isfinite(c)):
        raise InputError("need four finite corners (x, y)", "--corners")
    if not belt_width_mm > 0:
        raise InputError("belt width must be positive", "--belt-width-mm")
    xy = _ideal_normalized(camera, c)
    if not np.all(np.isfinite(xy)):
        raise InputError("a corner lies outside the lens model's valid field", "--corners")
    H = _unit_square_homography(xy)
    h1, h2, h3 = H[:, 0], H[:, 1], H[:, 2]
    lam = belt_width_mm / np.linalg.norm(h2)
    t = lam * h3
    if t[2] < 0:
        lam, t = -lam, -t
    r1 = lam * h1
    length = float(np.linalg.norm(r1))
    r1 /= length
    r2 = lam * h2 / belt_width_mm
    ortho = math.degrees(math.acos(np.clip(abs(r1 @ r2), 0, 1)))
    n = np.cross(r1, r2)
    n /= np.linalg.norm(n)
    distance = float(n @ t)
    if distance < 0:
        n, distance = -n, -distance
    s = default_px_per_mm(camera, n, distance) if px_per_mm is None else float(px_per_mm)
    R = virtual_rotation(n, r1)
    rect = np.stack(
        [t, t + r1 * length, t + r1 * length + r2 * belt_width_mm, t + r2 * belt_width_mm]
    )
    rect_v = rect @ R.T
    rect_mm = rect_v[:, :2] / rect_v[:, 2:3] * distance
    extent = None
    if crop_to_corners:
        lo, hi = rect_mm.min(0), rect_mm.max(0)
        extent = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    geo = geometry_from_plane(
        camera, n, distance, r1, px_per_mm=s, extent_mm=extent, camera_path=camera_path
    )
    rect_al = geo.camera_point_to_aligned(rect)
    geo.roi = _clip_roi(_inscribed_rect(rect_al), geo.aligned_size)
    geo.extra.update(
        rectangle_length_mm=length, orthogonality_deg=abs(90.0 - ortho), corners_aligned_px=rect_al
    )
    return geo


def _unit_square_homography(xy: np.ndarray) -> np.ndarray:
    """Homography (float64) taking (0,0), (1,0), (1,1), (0,1) to the four points ``xy``."""
    unit = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64)
    A = np.zeros((8, 8))
    b = np.zeros(8)
    for i, ((x, y), (u, v)) in enumerate(zip(unit, xy, strict=True)):
        A[2 * i] = [x, y, 1, 0, 0, 0, -u * x, -u * y]
        A[2 * i + 1] = [0, 0, 0, x, y, 1, -v * x, -v * y]
        b[2 * i], b[2 * i + 1] = u, v
    try:
        h = np.linalg.solve(A, b)
    except np.linalg.LinAlgError as exc:
        raise InputError("three of the corners are collinear", "--corners") from exc
    return np.append(h, 1.0).reshape(3, 3)


def _inscribed_rect(quad: np.ndarray) -> Roi:
    """Axis-aligned rectangle inside a roughly axis-aligned quadrilateral (any order)."""
    q = np.asarray(quad, dtype=np.float64).reshape(4, 2)
    xs = np.sort(q[:, 0])
    ys = np.sort(q[:, 1])
    x0, x1 = math.ceil(xs[1]), math.floor(xs[2])
    y0, y1 = math.ceil(ys[1]), math.floor(ys[2])
    return x0, y0, max(0, x1 - x0 + 1), max(0, y1 - y0 + 1)


def _clip_roi(roi: Roi, size: tuple[int, int]) -> Roi:
    x, y, w, h = roi
    x0, y0 = max(0, x), max(0, y)
    x1, y1 = min(size[0], x + w), min(size[1], y + h)
    return x0, y0, max(0, x1 - x0), max(0, y1 - y0)


def roi_from_corners(geometry: BeltGeometry, corners_px: np.ndarray) -> Roi:
    """ROI from four raw-image corners of the belt region (any order), as ``(x, y, w, h)``."""
    c = np.asarray(corners_px, dtype=np.float64).reshape(-1, 2)
    if c.shape != (4, 2):
        raise InputError("need four ROI corners", "--roi-corners")
    al = geometry.undistorted_to_aligned(
        _apply_h(geometry.undistorted_camera_matrix, _ideal_normalized(geometry.camera, c))
    )
    if not np.all(np.isfinite(al)):
        raise InputError("the ROI corners do not all map onto the belt plane", "--roi-corners")
    roi = _clip_roi(_inscribed_rect(al), geometry.aligned_size)
    if roi[2] < 1 or roi[3] < 1:
        raise InputError(f"the ROI corners enclose no part of the aligned belt image "
                         f"({geometry.aligned_width}x{geometry.aligned_height} px)",
                         "--roi-corners")
    return roi


# ---------------------------------------------------------------------------------- saving
REQUIRED_KEYS = (
    "homography",
    "aligned_width",
    "aligned_height",
    "px_per_mm",
    "belt_distance_mm",
    "roi",
    "camera",
)


def save_belt(
    geometry: BeltGeometry, path: str | Path, *, embed_camera: bool | None = None
) -> Path:
    """Write ``belt.yaml`` (OpenCV FileStorage).

    Args:
        geometry: what to write.
        path: destination ``.yaml``/``.yml``/``.xml``.
        embed_camera: write the camera keys inside ``camera`` (default: only when
            ``geometry.camera_path`` is unset); else ``camera`` holds the path, relative to
            ``belt.yaml``'s folder when possible.

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # encoded in memory and written whole (a full disk or a kill leaves no half file)
    fs = cv2.FileStorage(path.name, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    if not fs.isOpened():
        raise InputError("cannot open for writing", path)
    g = geometry
    fs.write("homography", g.homography)
    fs.write("aligned_width", g.aligned_width)
    fs.write("aligned_height", g.aligned_height)
    fs.write("px_per_mm", float(g.px_per_mm))
    fs.write("belt_distance_mm", float(g.belt_distance_mm))
    fs.write("roi", np.asarray(g.roi, dtype=np.int32).reshape(1, 4))
    fs.write("belt_direction", g.belt_direction.reshape(1, 3))
    fs.write("belt_normal", g.belt_normal.reshape(1, 3))
    fs.write("undistorted_camera_matrix", g.undistorted_camera_matrix)
    embed = g.camera_path is None if embed_camera is None else embed_camera
    if embed:
        fs.startWriteStruct("camera", cv2.FileNode_MAP)
        write_camera_node(fs, g.camera)
        fs.endWriteStruct()
    else:
        cam_path = Path(str(g.camera_path))
        try:
            rel = Path(_relpath(cam_path.resolve(), path.parent.resolve()))
        except ValueError:
            rel = cam_path.resolve()
        fs.write("camera", str(rel))
    made_for = g.calibrated_camera if g.calibrated_camera is not None else g.camera
    if not embed or camera_difference(made_for, g.camera):
        # a named camera file may change later; an embedded camera may not be the one the
        # geometry was made for: record that one
        fs.startWriteStruct("made_for_camera", cv2.FileNode_MAP)
        write_camera_node(fs, made_for)
        fs.endWriteStruct()
    for key, value in g.extra.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            fs.write(f"info_{key}", float(value))
    write_text_atomic(path, fs.releaseAndGetString())
    return path


def _relpath(target: Path, start: Path) -> str:
    return os.path.relpath(target, start)


def load_belt(path: str | Path, *, camera: CameraModel | None = None) -> BeltGeometry:
    """Read ``belt.yaml``.

    Args:
        path: the file.
        camera: use this camera instead of the one the file names or embeds.

    Raises:
        InputError: naming the file and the missing or bad key.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("belt file not found", path)
    fs = open_file_storage(path)
    try:
        for key in REQUIRED_KEYS:
            if fs.getNode(key).empty():
                raise InputError(f"missing key {key!r}", path)
        H = _mat(fs, "homography", path, (3, 3))
        w = _pos_int(fs, "aligned_width", path)
        h = _pos_int(fs, "aligned_height", path)
        s = _pos_real(fs, "px_per_mm", path)
        zb = _pos_real(fs, "belt_distance_mm", path)
        roi = _mat(fs, "roi", path, None).ravel()
        if roi.size != 4 or np.any(roi[2:] < 0):
            raise InputError("key 'roi' must hold x, y, w, h (w, h >= 0)", path)
        cam_path: str | None = None
        own: CameraModel | None = None  # the camera the file names or embeds
        node = fs.getNode("camera")
        if node.isString():
            cam_path = fs_text(node, "camera", path)
            p = Path(cam_path)
            if not p.is_absolute():
                p = path.parent / p
            try:
                own = load_camera(p)
            except InputError as exc:
                if camera is None:
                    raise InputError(f"key 'camera': {exc}", path) from exc
            cam_path = str(p)
        elif node.isMap():
            own = read_camera_node(node, f"{path} (key 'camera')")
        elif camera is None:
            raise InputError("key 'camera' must be a path or a map of camera keys", path)
        made_for = own
        record = fs.getNode("made_for_camera")
        if not record.empty():
            made_for = read_camera_node(record, f"{path} (key 'made_for_camera')")
        if camera is None:
            camera = own
        assert camera is not None
        Ku = (
            camera.camera_matrix
            if fs.getNode("undistorted_camera_matrix").empty()
            else _mat(fs, "undistorted_camera_matrix", path, (3, 3))
        )
        if fs.getNode("belt_normal").empty() or fs.getNode("belt_direction").empty():
            n, d = _decompose(H, Ku)
        else:
            n = _mat(fs, "belt_normal", path, None).ravel()
            d = _mat(fs, "belt_direction", path, None).ravel()
            if n.size != 3 or d.size != 3:
                raise InputError("keys 'belt_normal'/'belt_direction' must be 3-vectors", path)
    finally:
        fs.release()
    try:
        return BeltGeometry(
            camera=camera,
            homography=H,
            aligned_size=(w, h),
            px_per_mm=s,
            belt_distance_mm=zb,
            roi=tuple(int(v) for v in roi),  # type: ignore[arg-type]
            belt_direction=d,
            belt_normal=n,
            undistorted_camera_matrix=Ku,
            camera_path=cam_path,
            calibrated_camera=made_for,
        )
    except InputError as exc:  # a singular homography, a zero direction or normal
        raise InputError(str(exc), path) from exc


def camera_difference(a: CameraModel, b: CameraModel) -> str:
    """How two camera models differ, in words ("" when they are the same camera: image size,
    lens model, focal length within 0.2 %, principal point within 1 px, distortion)."""
    if tuple(a.image_size) != tuple(b.image_size):
        return f"image size {tuple(a.image_size)} vs {tuple(b.image_size)}"
    if a.model != b.model:
        return f"lens model {a.model} vs {b.model}"
    Ka, Kb = np.asarray(a.camera_matrix, float), np.asarray(b.camera_matrix, float)
    if not np.allclose([Ka[0, 0], Ka[1, 1]], [Kb[0, 0], Kb[1, 1]], rtol=2e-3):
        return f"focal length {Ka[0, 0]:.1f} vs {Kb[0, 0]:.1f} px"
    if not np.allclose([Ka[0, 2], Ka[1, 2]], [Kb[0, 2], Kb[1, 2]], atol=1.0):
        return (f"principal point ({Ka[0, 2]:.1f}, {Ka[1, 2]:.1f}) vs "
                f"({Kb[0, 2]:.1f}, {Kb[1, 2]:.1f}) px")
    da, db = (np.ravel(np.asarray(d, float)) for d in (a.dist_coeffs, b.dist_coeffs))
    n = max(da.size, db.size)
    da, db = np.pad(da, (0, n - da.size)), np.pad(db, (0, n - db.size))
    if not np.allclose(da, db, atol=1e-4, rtol=1e-2):
        return "distortion coefficients differ"
    return ""


def check_belt_camera(geometry: BeltGeometry, *, belt: str | Path | None = None,
                      camera: str | Path | None = None, allow_other_camera: bool = False,
                      override_hint: str = "--allow-other-camera") -> str | None:
    """Check that ``geometry`` is used with the camera it was made for.

    Args:
        geometry: the belt geometry, with the camera it will be used with in ``camera``
            (e.g. ``load_belt(path, camera=given)``) and the one it was made for in
            :attr:`~BeltGeometry.calibrated_camera`.
        belt: the belt file, named in the message.
        camera: the given camera's file, named in the message.
        allow_other_camera: a mismatch is a warning, not an error.
        override_hint: how the caller says ``allow_other_camera`` (named in the message).

    Returns:
        None when it is the same camera; the warning (one line) when it is another and
        ``allow_other_camera``.

    Raises:
        InputError: it is another camera (naming the belt file and the difference).
    """
    made_for = geometry.calibrated_camera
    difference = "" if made_for is None else camera_difference(made_for, geometry.camera)
    if not difference:
        return None
    given = f"than {camera} " if camera is not None else ""
    if not allow_other_camera:
        raise InputError(f"made for another camera {given}({difference}): calibrate the belt "
                         f"with this camera, or pass {override_hint}",
                         belt if belt is not None else "belt geometry")
    return (f"{belt if belt is not None else 'the belt geometry'} was made for another camera "
            f"{given}({difference}); used anyway ({override_hint}): heights and sizes may be "
            "wrong")


def _decompose(H: np.ndarray, Ku: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normal and direction from ``H K_u = K_v R_v`` (RQ decomposition)."""
    M = H @ Ku
    K, R = cv2.RQDecomp3x3(M)[1:3]
    K, R = np.asarray(K), np.asarray(R)
    # make the diagonal of K positive
    S = np.diag(np.sign(np.diag(K)))
    R = S @ R
    if np.linalg.det(R) < 0:
        R = -R
    return R[2], R[0]


def _mat(fs: cv2.FileStorage, key: str, path: Path, shape: tuple[int, int] | None) -> np.ndarray:
    node = fs.getNode(key)
    if node.isSeq():
        m = np.array([node.at(i).real() for i in range(node.size())], dtype=np.float64)
    elif node.isMap():
        m = read_matrix_node(node, key, path)
    else:
        raise InputError(f"key {key!r} is not a matrix", path)
    if shape is not None and m.shape != shape:
        raise InputError(f"key {key!r} must be {shape[0]}x{shape[1]}, got {m.shape}", path)
    if not np.all(np.isfinite(m)):
        raise InputError(f"key {key!r} has non-finite values", path)
    return m


def _pos_real(fs: cv2.FileStorage, key: str, path: Path) -> float:
    node = fs.getNode(key)
    if not node.isReal() and not node.isInt():
        raise InputError(f"key {key!r} must be a number", path)
    v = float(node.real())
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"key {key!r} must be positive, got {v}", path)
    return v


def _pos_int(fs: cv2.FileStorage, key: str, path: Path) -> int:
    v = _pos_real(fs, key, path)
    if v != int(v):
        raise InputError(f"key {key!r} must be an integer, got {v}", path)
    return int(v)


def corners_from_text(text: str | Sequence[float], *, option: str = "--corners"
                      ) -> np.ndarray:
    """Parse ``"x0,y0,x1,y1,x2,y2,x3,y3"`` (or a sequence of 8 numbers) into ``(4, 2)`` px.

    Raises:
        InputError: naming ``option``: not 8 finite numbers.
    """
    items = ([v for v in str(text).replace(";", ",").replace(" ", ",").split(",") if v]
             if isinstance(text, str) else list(text))
    try:
        vals = [float(v) for v in items]
    except (TypeError, ValueError):
        raise InputError(f"need 8 numbers x0,y0,...,x3,y3, got {text!r}", option) from None
    if len(vals) != 8:
        raise InputError(f"need 8 numbers x0,y0,...,x3,y3, got {len(vals)}", option)
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"the corners must be finite numbers, got {text!r}", option)
    return np.asarray(vals, dtype=np.float64).reshape(4, 2)
