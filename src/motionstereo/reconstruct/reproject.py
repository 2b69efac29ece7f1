"""Disparity -> depth, height above the belt and belt-frame coordinates, in millimetres.

The aligned belt image is the view of a virtual pinhole camera at the real camera's centre
whose optical axis is the belt normal and whose x axis is the travel direction; a motion-
stereo pair of aligned frames is therefore a rectified stereo pair with baseline equal to the
belt travel, and ``Z_v = f_v * B / d`` with ``f_v = Z_b * px_per_mm``.

Frames: virtual camera (X along travel, Y = n x d, Z = n, the normal pointing to the belt);
belt frame (x along travel, y across, z up = height, origin on the belt plane below the
camera centre); camera frame (the real camera's OpenCV frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from motionstereo.errors import InputError


@dataclass(frozen=True)
class AlignedCamera:
    """The virtual camera of (a crop of) the aligned belt image.

    Attributes:
        focal_px: ``f_v`` in pixels.
        principal_point_px: ``(cx, cy)`` in the (cropped) aligned image.
        belt_distance_mm: ``Z_b``.
        rotation_cam_from_virtual: ``(3, 3)`` virtual camera frame -> real camera frame.
    """

    focal_px: float
    principal_point_px: tuple[float, float]
    belt_distance_mm: float
    rotation_cam_from_virtual: np.ndarray

    @classmethod
    def from_geometry(cls, geometry, *, crop_to_roi: bool = True) -> AlignedCamera:
        """From a :class:`~motionstereo.belt.geometry.BeltGeometry`."""
        K = geometry.aligned_camera_matrix
        cx, cy = float(K[0, 2]), float(K[1, 2])
        if crop_to_roi:
            cx -= geometry.roi[0]
            cy -= geometry.roi[1]
        return cls(float(geometry.focal_px), (cx, cy), float(geometry.belt_distance_mm),
                   geometry.rotation.T.copy())

    def q_matrix(self, baseline_mm: float) -> np.ndarray:
        """OpenCV-style 4x4 ``Q``: ``[X Y Z W]^T = Q [u v d 1]^T`` in the virtual frame."""
        cx, cy = self.principal_point_px
        return np.array([
            [1.0, 0.0, 0.0, -cx],
            [0.0, 1.0, 0.0, -cy],
            [0.0, 0.0, 0.0, self.focal_px],
            [0.0, 0.0, 1.0 / baseline_mm, 0.0],
        ])


@dataclass(frozen=True)
class Reconstruction:
    """Per-pixel 3D of one pair (left image grid), NaN where invalid.

    Attributes:
        height_mm: ``(H, W)`` float32 height above the belt.
        depth_mm: ``(H, W)`` float32 real-camera Z.
        xyz_belt_mm: ``(H, W, 3)`` float32 belt-frame coordinates.
    """

    height_mm: np.ndarray
    depth_mm: np.ndarray
    xyz_belt_mm: np.ndarray


def reproject(
    disparity_px: np.ndarray, camera: AlignedCamera, *, baseline_mm: float
) -> Reconstruction:
    """Reproject a disparity map of a motion-stereo (or rectified binocular) pair.

    Args:
        disparity_px: ``(H, W)`` float disparity (total, not residual), NaN invalid.
        camera: the virtual camera of the left image.
        baseline_mm: belt travel (or rig baseline) between the two frames, > 0.

    Returns:
        The :class:`Reconstruction`.
    """
    d = np.asarray(disparity_px)
    if d.ndim != 2:
        raise InputError(f"disparity must be (H, W), got shape {d.shape}")
    if not np.issubdtype(d.dtype, np.floating):
        raise InputError(f"disparity must be a float array, got {d.dtype}")
    if not (np.isfinite(baseline_mm) and baseline_mm > 0):
        raise InputError(f"baseline must be > 0 mm, got {baseline_mm}")
    h, w = d.shape
    height = np.empty((h, w), np.float32)
    depth = np.empty((h, w), np.float32)
    xyz = np.empty((h, w, 3), np.float32)
    cx, cy = camera.principal_point_px
    _reproject_kernel(np.ascontiguousarray(d), float(cx), float(cy), float(camera.focal_px),
                      float(baseline_mm), float(camera.belt_distance_mm),
                      np.ascontiguousarray(camera.rotation_cam_from_virtual[2], np.float64),
                      height, depth, xyz)
    return Reconstruction(height, depth, xyz)


@numba.njit(cache=True, nogil=True, inline="always")
def write_invalid_point(height, depth, xyz, v, u):  # pragma: no cover - numba
    """NaN height, depth and xyz at pixel ``(v, u)`` (inside numba kernels)."""
    nan = np.float32(np.nan)
    height[v, u] = nan
    depth[v, u] = nan
    xyz[v, u, 0] = nan
    xyz[v, u, 1] = nan
    xyz[v, u, 2] = nan


@numba.njit(cache=True, nogil=True)
def _reproject_kernel(d, cx, cy, f, baseline, z_belt, r_depth, height, depth, xyz
                      ):  # pragma: no cover - numba
    # Q of ``AlignedCamera.q_matrix`` applied per pixel, in float64: W = d / B,
    # X = (u - cx) / W, Y = (v - cy) / W, Z = f / W
    h, w = d.shape
    for v in range(h):
        for u in range(w):
            dv = np.float64(d[v, u])
            if not (dv > 0.0 and dv < np.inf):
                write_invalid_point(height, depth, xyz, v, u)
                continue
            inv_w = baseline / dv
            X = (u - cx) * inv_w
            Y = (v - cy) * inv_w
            Z = f * inv_w
            hz = z_belt - Z
            height[v, u] = hz
            depth[v, u] = X * r_depth[0] + Y * r_depth[1] + Z * r_depth[2]
            xyz[v, u, 0] = X
            xyz[v, u, 1] = -Y
            xyz[v, u, 2] = hz


@numba.njit(cache=True, nogil=True)
def reproject_rays(d, f_times_b, cx_offset, rays_virtual, ray_depth, z_belt, height, depth, xyz
                   ):  # pragma: no cover - numba
    """Binocular reprojection on a rectified grid: ``d`` (H, W) float32 disparity (px), the
    unit-depth rays of the belt frame ``rays_virtual`` (H, W, 3) and the rays' camera depth
    ``ray_depth`` (H, W); writes ``height``/``depth`` (H, W) and ``xyz`` (H, W, 3), mm."""
    # rectified depth Z = f B / (d - cx_offset); a point is Z times its unit-depth ray
    h, w = d.shape
    for v in range(h):
        for u in range(w):
            disparity = np.float64(d[v, u]) - cx_offset
            if not (disparity > 0.0 and disparity < np.inf):
                write_invalid_point(height, depth, xyz, v, u)
                continue
            z = f_times_b / disparity
            hz = z_belt - z * rays_virtual[v, u, 2]
            height[v, u] = hz
            depth[v, u] = z * ray_depth[v, u]
            xyz[v, u, 0] = z * rays_virtual[v, u, 0]
            xyz[v, u, 1] = -z * rays_virtual[v, u, 1]
            xyz[v, u, 2] = hz


def height_to_disparity(height_mm: float | np.ndarray, camera: AlignedCamera,
                        *, baseline_mm: float) -> np.ndarray:
    """Disparity at which a point ``height_mm`` above the belt appears (inverse of the above)."""
    z = camera.belt_distance_mm - np.asarray(height_mm, dtype=np.float64)
    return camera.focal_px * baseline_mm / z


def disparity_to_height(disparity_px: np.ndarray, camera: AlignedCamera, *,
                        baseline_mm: float) -> np.ndarray:
    """Height above the belt (float32 mm, NaN where the disparity is NaN or not positive) of
    a disparity map: ``Z_b - f * B / d``, without the rest of :func:`reproject`."""
    d = np.asarray(disparity_px, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = camera.belt_distance_mm - camera.focal_px * baseline_mm / d
    h[~(d > 0)] = np.nan
    return h.astype(np.float32)
