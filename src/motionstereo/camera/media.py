"""Reading calibration input: a folder (or list) of images, or a video file (PyAV).

Only what calibration needs: greyscale frames with a name for reports. The pipeline's
``VideoSource`` (with timestamps) lives in :mod:`motionstereo.video`.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from motionstereo.errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
VIDEO_SUFFIXES = (".mp4", ".mkv", ".avi", ".mov", ".webm", ".m4v", ".mpg", ".mpeg", ".ts")


def is_video(path: str | Path) -> bool:
    """True when ``path`` is a file with a video suffix."""
    p = Path(path)
    return p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES


def list_images(
    source: str | Path | Sequence[str | Path], *, pattern: str | None = None
) -> list[Path]:
    """Image files of a folder (sorted by name), a glob pattern, or an explicit list.

    Args:
        source: a folder, a single image, a glob such as ``"data/left*.jpg"``, or a list.
        pattern: optional glob applied inside a folder (``"left*.jpg"``).

    Raises:
        InputError: when nothing matches.
    """
    if isinstance(source, (list, tuple)):
        files = [Path(s) for s in source]
        missing = [f for f in files if not f.is_file()]
        if missing:
            raise InputError("image not found", missing[0])
        return files
    p = Path(source)  # type: ignore[arg-type]
    if p.is_dir():
        it = p.glob(pattern) if pattern else p.iterdir()
        files = sorted(f for f in it if f.suffix.lower() in IMAGE_SUFFIXES and f.is_file())
    elif p.is_file():
        files = [p]
    else:
        files = sorted(f for f in p.parent.glob(p.name) if f.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError("no images found", source)  # type: ignore[arg-type]
    return files


def read_gray(path: str | Path) -> np.ndarray:
    """Read an image as 8-bit greyscale ``(H, W)``; raises :class:`InputError` if unreadable."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError("cannot read image", path)
    return img


def iter_video_gray(path: str | Path, *, step: int = 1) -> Iterator[tuple[int, np.ndarray]]:
    """Decode a video with PyAV, yielding ``(frame_index, gray (H, W) uint8)``.

    Args:
        path: the video file.
        step: keep every ``step``-th decoded frame (all frames are still decoded).
    """
    import av  # local import: start-up stays fast

    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as exc:  # type: ignore[attr-defined]
        raise InputError(f"cannot open video ({exc})", path) from exc
    try:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        for i, frame in enumerate(container.decode(stream)):
            if i % step == 0:
                yield i, frame.to_ndarray(format="gray")
    except av.error.FFmpegError as exc:  # type: ignore[attr-defined]
        raise InputError(f"cannot decode video ({exc})", path) from exc
    finally:
        container.close()


def count_video_frames(path: str | Path) -> int:
    """Frame count from the container header (0 when unknown)."""
    import av

    try:
        with av.open(str(path)) as container:
            return int(container.streams.video[0].frames or 0)
    except (av.error.FFmpegError, OSError, IndexError):  # type: ignore[attr-defined]
        return 0
