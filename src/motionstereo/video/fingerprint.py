"""A cheap content fingerprint of a clip, so a run and its ground truth can be matched.

Hashing a multi-hour video whole would take longer than some runs; the fingerprint hashes
the file's size and its first and last MiB (for an image folder: the names and sizes of its
images), which tells any two different clips apart in practice.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_CHUNK = 1 << 20


def clip_fingerprint(path: str | Path) -> str | None:
    """``sha256:...`` of a video file or an image folder; None when it is neither."""
    p = Path(path)
    h = hashlib.sha256()
    if p.is_file():
        size = p.stat().st_size
        h.update(str(size).encode())
        with open(p, "rb") as fh:
            h.update(fh.read(_CHUNK))
            if size > _CHUNK:
                fh.seek(max(size - _CHUNK, _CHUNK))
                h.update(fh.read(_CHUNK))
        return "sha256:" + h.hexdigest()
    if p.is_dir():
        for f in sorted(p.iterdir()):
            if f.is_file() and f.suffix.lower() in (".png", ".jpg", ".jpeg", ".tif", ".tiff",
                                                    ".bmp"):
                h.update(f"{f.name}:{f.stat().st_size};".encode())
        return "sha256:" + h.hexdigest()
    return None
