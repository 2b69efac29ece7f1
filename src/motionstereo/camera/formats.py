"""Camera file formats.

``camera.yaml`` is OpenCV FileStorage with ``camera_matrix``, ``distortion_coefficients``,
``image_width``, ``image_height`` and ``distortion_model`` (``pinhole`` or ``fisheye``).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from motionstereo.camera.model import CameraModel
from motionstereo.errors import InputError


def save_camera(camera: CameraModel, path: str | Path) -> Path:
    """Write ``camera`` as OpenCV FileStorage (YAML or XML by suffix).

    Args:
        camera: the model to write.
        path: destination, ``.yaml``/``.yml``/``.xml``.

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise InputError("cannot open for writing", path)
    fs.write("image_width", int(camera.width))
    fs.write("image_height", int(camera.height))
    fs.write("distortion_model", camera.model)
    fs.write("camera_matrix", camera.camera_matrix)
    fs.write("distortion_coefficients", camera.dist_coeffs.reshape(1, -1))
    if camera.rms_px is not None:
        fs.write("rms_px", float(camera.rms_px))
    fs.release()
    return path


def load_camera(path: str | Path) -> CameraModel:
    """Read a camera written by :func:`save_camera` (OpenCV FileStorage).

    Raises:
        InputError: naming the file and the missing or bad key.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("camera file not found", path)
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except cv2.error as exc:
        message = f"not a readable OpenCV FileStorage file ({exc.msg.strip()})"
        raise InputError(message, path) from exc
    if not fs.isOpened():
        raise InputError("not a readable OpenCV FileStorage file", path)
    try:
        K = _read_mat(fs, path, ("camera_matrix", "Camera_Matrix", "K", "cameraMatrix"))
        d = _read_mat(
            fs, path, ("distortion_coefficients", "Distortion_Coefficients", "dist_coeffs", "D")
        )
        w = _read_int(fs, path, ("image_width", "imageWidth", "width"))
        h = _read_int(fs, path, ("image_height", "imageHeight", "height"))
        model_node = fs.getNode("distortion_model")
        model = model_node.string() if not model_node.empty() else "pinhole"
        rms_node = fs.getNode("rms_px")
        rms = None if rms_node.empty() else float(rms_node.real())
    finally:
        fs.release()
    if model in ("plumb_bob", "rational_polynomial", "radtan"):
        model = "pinhole"
    if model == "equidistant":
        model = "fisheye"
    try:
        return CameraModel(K, d.ravel(), (w, h), model, rms)  # type: ignore[arg-type]
    except InputError as exc:
        raise InputError(str(exc), path) from exc


def _read_mat(fs: cv2.FileStorage, path: Path, keys: tuple[str, ...]) -> np.ndarray:
    for key in keys:
        node = fs.getNode(key)
        if not node.empty():
            mat = node.mat()
            if mat is None:
                raise InputError(f"key {key!r} is not a matrix", path)
            return np.asarray(mat, dtype=np.float64)
    raise InputError(f"missing key {keys[0]!r}", path)


def _read_int(fs: cv2.FileStorage, path: Path, keys: tuple[str, ...]) -> int:
    for key in keys:
        node = fs.getNode(key)
        if not node.empty():
            return int(node.real())
    raise InputError(f"missing key {keys[0]!r}", path)
