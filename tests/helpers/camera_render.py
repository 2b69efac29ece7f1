"""A tiny exact chessboard renderer through a :class:`CameraModel` (for tests)."""

from __future__ import annotations

import cv2
import numpy as np

from motionstereo.camera.calibrate import BoardSpec
from motionstereo.camera.model import CameraModel


def rot(rx_deg: float, ry_deg: float, rz_deg: float) -> np.ndarray:
    """Rotation from Euler angles (x, then y, then z), degrees."""
    return (
        cv2.Rodrigues(np.radians([0.0, 0.0, rz_deg]))[0]
        @ cv2.Rodrigues(np.radians([0.0, ry_deg, 0.0]))[0]
        @ cv2.Rodrigues(np.radians([rx_deg, 0.0, 0.0]))[0]
    )


class ChessboardRenderer:
    """Renders a chessboard (white margin of one square) on grey through a lens model.

    Args:
        camera: the lens.
        board: chessboard spec (inner corners, square size).
        supersample: rays per pixel along each axis.
    """

    def __init__(self, camera: CameraModel, board: BoardSpec, *, supersample: int = 2) -> None:
        self.camera = camera
        self.board = board
        w, h = camera.image_size
        offs = (np.arange(supersample) + 0.5) / supersample - 0.5
        v, u = np.mgrid[0:h, 0:w].astype(np.float64)
        xy = []
        for dy in offs:
            for dx in offs:
                uv = np.stack([(u + dx).ravel(), (v + dy).ravel()], 1)
                xy.append(camera.unproject(uv))
        self.rays = np.stack(xy).astype(np.float32)  # (S, H*W, 3), Z = 1

    def render(
        self, R: np.ndarray, t: np.ndarray, *, noise: float = 1.0, blur: float = 0.0, seed: int = 0
    ) -> np.ndarray:
        """Image ``(H, W)`` uint8 of the board at pose ``R, t`` (board -> camera, mm)."""
        s = self.board.square_mm
        c, r = self.board.pattern_size
        # ideal normalized coordinates -> board plane: inverse of the homography [r1 r2 t]
        Hinv = np.linalg.inv(np.stack([R[:, 0], R[:, 1], t], axis=1)).astype(np.float32)
        q = self.rays @ Hinv.T
        with np.errstate(invalid="ignore", divide="ignore"):
            x = q[..., 0] / q[..., 2]
            y = q[..., 1] / q[..., 2]
        front = q[..., 2] > 0  # the ray meets the plane in front of the camera
        ix, iy = np.floor(x / s), np.floor(y / s)
        on_squares = (ix >= -1) & (ix <= c - 1) & (iy >= -1) & (iy <= r - 1)
        on_board = (x >= -2 * s) & (x <= (c + 1) * s) & (y >= -2 * s) & (y <= (r + 1) * s)
        val = np.where(on_board & front, np.float32(235.0), np.float32(90.0))
        val[on_squares & front & ((ix + iy) % 2 == 0)] = 25.0
        img = val.mean(0).reshape(self.camera.height, self.camera.width).astype(np.float64)
        if blur > 0:
            img = cv2.GaussianBlur(img, (0, 0), blur)
        rng = np.random.default_rng(seed)
        img = img + rng.normal(0, noise, img.shape)
        return np.clip(np.round(img), 0, 255).astype(np.uint8)


def spread_poses(
    camera: CameraModel,
    board: BoardSpec,
    n: int,
    *,
    distance_mm: float,
    max_tilt_deg: float = 35.0,
    seed: int = 0,
    margin_px: float = 8.0,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Board poses whose corners are fully visible, centred over a grid that reaches the
    image corners, with tilts up to ``max_tilt_deg``."""
    rng = np.random.default_rng(seed)
    obj = board.object_points()
    centre = obj.mean(0)
    w, h = camera.image_size
    poses = []
    targets = [(fx, fy) for fy in (0.0, 0.5, 1.0) for fx in (0.0, 0.35, 0.65, 1.0)]
    k = 0
    while len(poses) < n and k < 20 * n:
        fx, fy = targets[k % len(targets)]
        k += 1
        R = rot(*rng.uniform(-max_tilt_deg, max_tilt_deg, 2), rng.uniform(-25, 25))
        dist = distance_mm * rng.uniform(0.85, 1.2)
        # slide the board from the target towards the image centre until it fits
        for alpha in np.linspace(1.0, 0.0, 21):
            px = 0.5 + alpha * (fx - 0.5), 0.5 + alpha * (fy - 0.5)
            ray = camera.unproject(np.array([[px[0] * (w - 1), px[1] * (h - 1)]]))[0]
            if not np.all(np.isfinite(ray)):
                continue
            t = ray / np.linalg.norm(ray) * dist - R @ centre
            uv = camera.project(obj @ R.T + t)
            if not np.all(np.isfinite(uv)):
                continue
            if (
                (uv.min(0) >= margin_px).all()
                and uv[:, 0].max() <= w - 1 - margin_px
                and (uv[:, 1].max() <= h - 1 - margin_px)
            ):
                poses.append((R, t))
                break
    return poses
