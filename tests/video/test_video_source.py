"""Video sources: real timestamps, damage counting, clear errors."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.video.source import (
    ImageFolderSource,
    OpenCVSource,
    PyAVSource,
    open_source,
)

TB = Fraction(1, 90000)
SIZE = (96, 64)


def _encode(path: Path, pts_s: list[float], *, fmt: str | None = None) -> None:
    c = av.open(str(path), "w", format=fmt)
    st = c.add_stream("libx264", rate=25)
    st.width, st.height = SIZE
    st.pix_fmt = "yuv420p"
    st.time_base = TB
    st.codec_context.time_base = TB
    rng = np.random.default_rng(0)
    for i, t in enumerate(pts_s):
        img = np.full((SIZE[1], SIZE[0], 3), (i * 9) % 250, np.uint8)
        img[:8, :8] = rng.integers(0, 255, (8, 8, 3))
        f = av.VideoFrame.from_ndarray(img, format="rgb24")
        f.pts = round(t / TB)
        f.time_base = TB
        for p in st.encode(f):
            c.mux(p)
    for p in st.encode():
        c.mux(p)
    c.close()


GAPPY = [0.0, 0.04, 0.08, 0.16, 0.2, 0.24, 0.36, 0.4, 0.44]


def test_pyav_yields_real_timestamps_with_gaps(tmp_path: Path) -> None:
    path = tmp_path / "gaps.mp4"
    _encode(path, GAPPY)
    src = open_source(path)
    assert isinstance(src, PyAVSource)
    assert src.size == SIZE and src.nominal_fps == pytest.approx(25.0)
    t, frames = src.read_all()
    np.testing.assert_allclose(t, GAPPY, atol=1e-4)
    assert frames[0].shape == (SIZE[1], SIZE[0], 3) and frames[0].dtype == np.uint8
    assert src.stats.frames == len(GAPPY) and not src.stats.damaged
    # a second pass starts again
    assert len(src.read_all()[0]) == len(GAPPY)


def test_opencv_fallback_reads_the_same_times(tmp_path: Path) -> None:
    path = tmp_path / "gaps.mp4"
    _encode(path, GAPPY)
    t, _ = OpenCVSource(path).read_all()
    np.testing.assert_allclose(t, GAPPY, atol=2e-3)


def test_damaged_stream_is_counted_and_skipped(tmp_path: Path) -> None:
    path = tmp_path / "clip.ts"
    _encode(path, [i * 0.04 for i in range(60)], fmt="mpegts")
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(0)
    for k in rng.integers(len(data) // 4, 3 * len(data) // 4, 40):
        data[k : k + 50] = bytes(50)
    bad = tmp_path / "damaged.ts"
    bad.write_bytes(bytes(data))
    src = open_source(bad)
    with pytest.warns(UserWarning, match="corrupt"):
        t, _ = src.read_all()
    assert 0 < len(t) < 60
    assert src.stats.corrupt_packets + src.stats.corrupt_frames > 0
    assert np.all(np.diff(t) > 0)


@pytest.mark.parametrize("kind", ["missing", "empty", "truncated", "garbage"])
def test_unreadable_inputs_name_the_file(tmp_path: Path, kind: str) -> None:
    path = tmp_path / f"{kind}.mp4"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "garbage":
        path.write_bytes(b"not a video at all" * 100)
    elif kind == "truncated":
        full = tmp_path / "full.mp4"
        _encode(full, [i * 0.04 for i in range(40)])
        path.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    with pytest.raises(InputError) as info:
        src = open_source(path)
        src.read_all()
    assert str(path) in str(info.value)


def test_image_folder_with_fps_and_sidecar_csv(tmp_path: Path) -> None:
    for i in range(5):
        cv2.imwrite(str(tmp_path / f"img_{i:03d}.png"), np.full((20, 30, 3), i * 40, np.uint8))
    t, frames = ImageFolderSource(tmp_path, fps=10).read_all()
    np.testing.assert_allclose(t, np.arange(5) / 10)
    assert frames[3][0, 0, 0] == 120
    (tmp_path / "timestamps.csv").write_text(
        "file,t_s\n" + "".join(f"img_{i:03d}.png,{0.5 + 0.04 * i + (0.04 if i > 2 else 0)}\n"
                               for i in range(5)))
    src = open_source(tmp_path)
    t, _ = src.read_all()
    np.testing.assert_allclose(t, [0.5, 0.54, 0.58, 0.66, 0.70])
    (tmp_path / "timestamps.csv").write_text("file,t_s\nimg_000.png,0\n")
    with pytest.raises(InputError, match="no timestamp"):
        ImageFolderSource(tmp_path)
    empty = tmp_path / "none"
    empty.mkdir()
    with pytest.raises(InputError, match="no images"):
        ImageFolderSource(empty, fps=5)
