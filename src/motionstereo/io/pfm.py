"""Portable Float Map (PFM) reading and writing.

Format: a header ``PF`` (3 channels) or ``Pf`` (1 channel), ``width height``, and a scale whose
sign gives the byte order (negative = little-endian), then float32 rows stored bottom-up.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from motionstereo.errors import InputError


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a PFM file.

    Args:
        path: file to read.

    Returns:
        ``(H, W)`` or ``(H, W, 3)`` float32 array, top row first (``inf`` kept as stored).

    Raises:
        InputError: not a PFM file, or truncated.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path) from None
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace():
            pos += 1
        if start == pos:
            raise InputError("truncated PFM header", path)
        tokens.append(data[start:pos])
    pos += 1  # the single whitespace character after the scale
    magic = tokens[0]
    if magic not in (b"PF", b"Pf"):
        raise InputError(f"not a PFM file (magic {magic[:8]!r})", path)
    try:
        width, height = int(tokens[1]), int(tokens[2])
        scale = float(tokens[3])
    except ValueError:
        raise InputError("malformed PFM header", path) from None
    if width <= 0 or height <= 0 or scale == 0:
        raise InputError(f"bad PFM size {width}x{height} or scale {scale}", path)
    channels = 3 if magic == b"PF" else 1
    dtype = np.dtype("<f4") if scale < 0 else np.dtype(">f4")
    count = width * height * channels
    if len(data) - pos < count * 4:
        raise InputError(
            f"truncated PFM data: {len(data) - pos} bytes for {width}x{height}x{channels}", path
        )
    arr = np.frombuffer(data, dtype=dtype, count=count, offset=pos).astype(np.float32)
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.ascontiguousarray(arr.reshape(shape)[::-1])


def write_pfm(path: str | Path, image: np.ndarray, *, little_endian: bool = True) -> None:
    """Write a PFM file (NaN and ``inf`` are stored as they are).

    Args:
        path: file to write.
        image: ``(H, W)`` or ``(H, W, 3)`` array, converted to float32, top row first.
        little_endian: byte order (scale -1.0 when True, +1.0 otherwise).
    """
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3) or arr.size == 0:
        raise InputError(f"PFM needs an HxW or HxWx3 array, got shape {arr.shape}", path)
    magic = b"PF" if arr.ndim == 3 else b"Pf"
    dtype = np.dtype("<f4") if little_endian else np.dtype(">f4")
    body = np.ascontiguousarray(arr[::-1].astype(dtype)).tobytes()
    header = b"%s\n%d %d\n%s\n" % (
        magic,
        arr.shape[1],
        arr.shape[0],
        b"-1.0" if little_endian else b"1.0",
    )
    Path(path).write_bytes(header + body)
