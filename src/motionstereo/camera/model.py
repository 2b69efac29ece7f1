"""Camera model: intrinsics, lens distortion (OpenCV pinhole or fisheye), (un)projection.

Conventions: pixel (u, v) with u = column, v = row, pixel centres at integer coordinates (as in
OpenCV). Camera frame: X right, Y down, Z forward, millimetres.

Distortion models, matching OpenCV exactly:

* ``pinhole``: radial-tangential ``k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4]]]`` (4, 5, 8, 12 or
  14 coefficients; the tilted-sensor terms of a 14-vector must be zero).
* ``fisheye``: equidistant ``k1 k2 k3 k4`` (``theta_d = theta (1 + k1 theta^2 + ...)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import cv2
import numpy as np

from motionstereo.errors import InputError

LensModel = Literal["pinhole", "fisheye"]
_PINHOLE_SIZES = (4, 5, 8, 12, 14)


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of one camera.

    Attributes:
        camera_matrix: 3x3 float64 K, pixels.
        dist_coeffs: 1-D float64 distortion coefficients for ``model``.
        image_size: ``(width_px, height_px)``.
        model: ``"pinhole"`` (OpenCV radial-tangential) or ``"fisheye"`` (equidistant).
        rms_px: reprojection RMS of the calibration that produced it, if known.
    """

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    image_size: tuple[int, int]
    model: LensModel = "pinhole"
    rms_px: float | None = None
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        K = np.asarray(self.camera_matrix, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise InputError(f"camera_matrix must be a finite 3x3 with fx, fy > 0, got {K!r}")
        d = np.asarray(self.dist_coeffs, dtype=np.float64).ravel()
        if self.model == "fisheye":
            if d.size == 0:
                d = np.zeros(4)
            if d.size != 4:
                raise InputError(f"fisheye distortion needs 4 coefficients, got {d.size}")
        elif self.model == "pinhole":
            if d.size == 0:
                d = np.zeros(5)
            if d.size not in _PINHOLE_SIZES:
                raise InputError(
                    f"pinhole distortion needs {_PINHOLE_SIZES} coefficients, got {d.size}"
                )
            if d.size == 14 and np.any(d[12:] != 0):
                raise InputError("tilted-sensor distortion terms (tauX, tauY) are not supported")
        else:
            raise InputError(f"unknown distortion model {self.model!r} (pinhole or fisheye)")
        w, h = (int(v) for v in self.image_size)
        if w <= 0 or h <= 0:
            raise InputError(f"image_size must be positive, got {self.image_size!r}")
        object.__setattr__(self, "camera_matrix", K)
        object.__setattr__(self, "dist_coeffs", d)
        object.__setattr__(self, "image_size", (w, h))

    # ------------------------------------------------------------------ basic properties
    @property
    def width(self) -> int:
        """Image width in pixels."""
        return self.image_size[0]

    @property
    def height(self) -> int:
        """Image height in pixels."""
        return self.image_size[1]

    @property
    def focal_px(self) -> tuple[float, float]:
        """``(fx, fy)`` in pixels."""
        return float(self.camera_matrix[0, 0]), float(self.camera_matrix[1, 1])

    @property
    def principal_point_px(self) -> tuple[float, float]:
        """``(cx, cy)`` in pixels."""
        return float(self.camera_matrix[0, 2]), float(self.camera_matrix[1, 2])

    @property
    def is_distorted(self) -> bool:
        """True when any distortion coefficient is non-zero."""
        return bool(np.any(self.dist_coeffs != 0))

    def with_size(self, image_size: tuple[int, int]) -> CameraModel:
        """The same lens on a sensor scaled to ``image_size`` (K scaled, distortion kept)."""
        sx = image_size[0] / self.width
        sy = image_size[1] / self.height
        K = self.camera_matrix.copy()
        K[0, :] *= sx
        K[1, :] *= sy
        # principal point follows pixel-centre convention: (c + 0.5) * s - 0.5
        K[0, 2] = (self.camera_matrix[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (self.camera_matrix[1, 2] + 0.5) * sy - 0.5
        return replace(self, camera_matrix=K, image_size=tuple(image_size), rms_px=None)

    # ------------------------------------------------------------------ distortion
    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Apply lens distortion to ideal normalized coordinates.

        Args:
            xy: ``(N, 2)`` ideal normalized coordinates ``(X/Z, Y/Z)``.

        Returns:
            ``(N, 2)`` distorted normalized coordinates (before K).
        """
        xy = _as_points(xy, 2, "xy")
        x, y = xy[:, 0], xy[:, 1]
        d = self.dist_coeffs
        if self.model == "fisheye":
            r = np.hypot(x, y)
            theta = np.arctan(r)
            t2 = theta * theta
            theta_d = theta * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))
            scale = np.where(r > 1e-12, theta_d / np.maximum(r, 1e-300), 1.0)
            return xy * scale[:, None]
        k = np.zeros(14)
        k[: d.size] = d
        k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = k[:12]
        r2 = x * x + y * y
        radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) + s1 * r2 + s2 * r2 * r2
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y + s3 * r2 + s4 * r2 * r2
        return np.stack([xd, yd], axis=1)

    def undistort_normalized(
        self, xy_distorted: np.ndarray, *, iterations: int = 30, tol: float = 1e-12
    ) -> np.ndarray:
        """Invert :meth:`distort_normalized` by Newton's method (exact to ``tol``).

        OpenCV's fixed-point undistortion can stall near the corners of strongly distorted
        lenses; Newton's method with a numerical Jacobian converges quadratically there.

        Args:
            xy_distorted: ``(N, 2)`` distorted normalized coordinates.
            iterations: maximum Newton steps.
            tol: convergence threshold on the residual (normalized units).

        Returns:
            ``(N, 2)`` ideal normalized coordinates; NaN where no inverse exists.
        """
        target = _as_points(xy_distorted, 2, "xy_distorted")
        if not self.is_distorted:
            return target.copy()
        if self.model == "fisheye":
            return self._undistort_fisheye(target, iterations, tol)
        xy = target.copy()
        eps = 1e-7
        active = np.ones(len(xy), dtype=bool)
        for _ in range(iterations):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            p = xy[idx]
            f = self.distort_normalized(p) - target[idx]
            jx = (self.distort_normalized(p + [eps, 0]) - self.distort_normalized(p - [eps, 0]))
            jy = (self.distort_normalized(p + [0, eps]) - self.distort_normalized(p - [0, eps]))
            a, c = jx[:, 0] / (2 * eps), jx[:, 1] / (2 * eps)
            b, dd = jy[:, 0] / (2 * eps), jy[:, 1] / (2 * eps)
            det = a * dd - b * c
            det = np.where(np.abs(det) < 1e-15, np.nan, det)
            step_x = (dd * f[:, 0] - b * f[:, 1]) / det
            step_y = (-c * f[:, 0] + a * f[:, 1]) / det
            xy[idx, 0] -= step_x
            xy[idx, 1] -= step_y
            done = np.abs(f).max(axis=1) < tol
            active[idx[done | ~np.isfinite(step_x)]] = False
        residual = np.abs(self.distort_normalized(xy) - target).max(axis=1)
        xy[~(residual < 1e-9)] = np.nan
        return xy

    def _undistort_fisheye(self, target: np.ndarray, iterations: int, tol: float) -> np.ndarray:
        d = self.dist_coeffs
        theta_d = np.hypot(target[:, 0], target[:, 1])
        theta = theta_d.copy()
        for _ in range(iterations):
            t2 = theta * theta
            f = theta * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])))) - theta_d
            df = 1 + t2 * (3 * d[0] + t2 * (5 * d[1] + t2 * (7 * d[2] + t2 * 9 * d[3])))
            theta = theta - f / df
            if np.all(np.abs(f) < tol):
                break
        ok = (theta >= 0) & (theta < np.pi / 2)
        ratio = np.tan(np.where(ok, theta, 0)) / np.maximum(theta_d, 1e-300)
        scale = np.where(theta_d > 1e-12, ratio, 1.0)
        out = target * scale[:, None]
        out[~ok] = np.nan
        return out

    # ------------------------------------------------------------------ (un)projection
    def project(self, points_cam_mm: np.ndarray) -> np.ndarray:
        """Project camera-frame points to distorted pixels.

        Args:
            points_cam_mm: ``(N, 3)`` points in the camera frame (any unit; Z > 0 in front).

        Returns:
            ``(N, 2)`` pixel coordinates ``(u, v)``; NaN for points with Z <= 0.
        """
        P = _as_points(points_cam_mm, 3, "points_cam_mm")
        z = P[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = P[:, :2] / z[:, None]
        xy[~(z > 0)] = np.nan
        return self.normalized_to_pixels(self.distort_normalized(xy))

    def normalized_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Apply K to ``(N, 2)`` (distorted) normalized coordinates."""
        K = self.camera_matrix
        u = K[0, 0] * xy[:, 0] + K[0, 1] * xy[:, 1] + K[0, 2]
        v = K[1, 1] * xy[:, 1] + K[1, 2]
        return np.stack([u, v], axis=1)

    def pixels_to_normalized(self, uv: np.ndarray) -> np.ndarray:
        """Remove K from ``(N, 2)`` pixels, giving distorted normalized coordinates."""
        uv = _as_points(uv, 2, "uv")
        K = self.camera_matrix
        y = (uv[:, 1] - K[1, 2]) / K[1, 1]
        x = (uv[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        return np.stack([x, y], axis=1)

    def unproject(self, uv: np.ndarray) -> np.ndarray:
        """Rays through distorted pixels.

        Args:
            uv: ``(N, 2)`` pixel coordinates.

        Returns:
            ``(N, 3)`` ray directions in the camera frame scaled to ``Z = 1`` (so a depth Z
            gives the point ``Z * ray``); NaN where the lens model has no inverse.
        """
        xy = self.undistort_normalized(self.pixels_to_normalized(uv))
        return np.concatenate([xy, np.ones((len(xy), 1))], axis=1)

    def pixel_rays(self) -> np.ndarray:
        """Rays (``Z = 1``) through every pixel centre, shape ``(H, W, 3)``."""
        v, u = np.mgrid[0 : self.height, 0 : self.width]
        uv = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
        return self.unproject(uv).reshape(self.height, self.width, 3)

    # ------------------------------------------------------------------ undistortion
    def undistort_maps(
        self,
        new_camera_matrix: np.ndarray | None = None,
        new_size: tuple[int, int] | None = None,
        rotation: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Float32 remap tables from an ideal pinhole view to this (distorted) camera.

        Args:
            new_camera_matrix: K of the undistorted view (default: this camera's K).
            new_size: ``(width, height)`` of the undistorted view (default: this size).
            rotation: optional 3x3 rectifying rotation, as in ``cv2.initUndistortRectifyMap``.

        Returns:
            ``(map_x, map_y)``, each ``(H', W')`` float32, for ``cv2.remap``.
        """
        Knew = self.camera_matrix if new_camera_matrix is None else np.asarray(new_camera_matrix)
        size = self.image_size if new_size is None else tuple(int(s) for s in new_size)
        R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
        if self.model == "fisheye":
            m1, m2 = cv2.fisheye.initUndistortRectifyMap(
                self.camera_matrix, self.dist_coeffs, R, Knew, size, cv2.CV_32FC1
            )
        else:
            m1, m2 = cv2.initUndistortRectifyMap(
                self.camera_matrix, self.dist_coeffs, R, Knew, size, cv2.CV_32FC1
            )
        return m1, m2


def _as_points(a: np.ndarray, dim: int, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1 and arr.size == dim:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise InputError(f"{name} must have shape (N, {dim}), got {arr.shape}")
    return arr
