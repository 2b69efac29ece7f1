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


def _named_folder(folder: Path, times_ns: list[int], side: str) -> None:
    """Images named like a stereo recorder's, ``<s>_<ns>_<side>.png``, pixel = index."""
    for i, t in enumerate(times_ns):
        s, ns = divmod(t, 10**9)
        cv2.imwrite(str(folder / f"{s}_{ns}_{side}.png"), np.full((6, 8, 3), i, np.uint8))


def test_timestamps_from_names_equal_the_sidecar_and_sort_by_time(tmp_path: Path) -> None:
    from motionstereo.video.source import times_from_names

    # epoch times with nanoseconds that are not zero-padded: name order is not time order
    t0 = 1_610_000_000 * 10**9
    times_ns = [t0 + k * 33_333_333 + (5 if k % 2 else 0) for k in range(40)]
    _named_folder(tmp_path, times_ns, "Left")
    _named_folder(tmp_path, times_ns[::3], "Right")  # the other camera, in the same folder
    src = ImageFolderSource(tmp_path, timestamps_from_names=r"(\d+)_(\d+)_Left")
    with pytest.warns(UserWarning, match=r"14 image\(s\) whose names do not match"):
        t, frames = src.read_all()
    assert [int(f[0, 0, 0]) for f in frames] == list(range(40))  # time order, not name order
    np.testing.assert_allclose(t - t[0], (np.array(times_ns) - t0) / 1e9, atol=1e-6)
    assert abs(src.nominal_fps - 30.0) < 1e-3
    # the same times from a sidecar CSV written by hand
    sidecar = tmp_path / "left.csv"
    names = sorted(p.name for p in tmp_path.glob("*_Left.png"))
    stamps = times_from_names(names, r"(\d+)_(\d+)_Left")
    rows = [f"{n},{float(s)!r}\n" for n, s in zip(names, stamps, strict=True)]
    sidecar.write_text("file,t_s\n" + "".join(rows))
    left_only = tmp_path / "left"
    left_only.mkdir()
    for p in tmp_path.glob("*_Left.png"):
        p.rename(left_only / p.name)
    t_csv, _ = ImageFolderSource(left_only, timestamps_csv=sidecar).read_all()
    t_names, _ = ImageFolderSource(left_only,
                                   timestamps_from_names=r"(\d+)_(\d+)_Left").read_all()
    np.testing.assert_array_equal(t_csv, t_names)
    # named groups: milliseconds
    np.testing.assert_allclose(times_from_names(["f_1500.png", "x.png"], r"f_(?P<ms>\d+)"),
                               [1.5, np.nan])
    np.testing.assert_allclose(times_from_names(["a_0.25.png"], r"a_([\d.]+)\.png"), [0.25])


@pytest.mark.parametrize(("pattern", "message"), [
    (r"(\d+", "not a regular expression"),
    (r"frame", "needs one group"),
    (r"(?P<minutes>\d+)", "named groups must be"),
    (r"zzz_(\d+)", "no image name matches"),
])
def test_bad_name_patterns_are_named(tmp_path: Path, pattern: str, message: str) -> None:
    _named_folder(tmp_path, [10**9, 2 * 10**9], "Left")
    with pytest.raises(InputError, match=message):
        ImageFolderSource(tmp_path, timestamps_from_names=pattern)


def test_folder_timing_is_one_and_only_for_folders(tmp_path: Path) -> None:
    _named_folder(tmp_path, [10**9, 10**9 + 5, 2 * 10**9], "Left")
    with pytest.raises(InputError, match="same time stamp"):
        ImageFolderSource(tmp_path, timestamps_from_names=r"(\d+)_\d+_Left")
    with pytest.raises(InputError, match="give one timing"):
        ImageFolderSource(tmp_path, fps=10, timestamps_from_names=r"(\d+)_(\d+)_Left")
    with pytest.raises(InputError, match="needs a timing: --fps, --timestamps-from-names"):
        ImageFolderSource(tmp_path)
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"\0" * 100)
    with pytest.raises(InputError, match="for image folders") as info:
        open_source(video, fps=25.0)
    assert "clip.mp4" in str(info.value)
    # --fps wins over a sidecar in the folder, and says so when read
    (tmp_path / "timestamps.csv").write_text("frame,t_s\n0,0\n1,1\n2,2\n")
    src = ImageFolderSource(tmp_path, fps=10)
    with pytest.warns(UserWarning, match="timestamps.csv in the folder not used"):
        t, _ = src.read_all()
    np.testing.assert_allclose(t, [0.0, 0.1, 0.2])


def test_frames_pair_by_time_when_recorders_drop_different_frames() -> None:
    from motionstereo.video.pairing import PairingStats, pair_by_time

    interval = 1 / 30
    left = [(k * interval, k) for k in range(12) if k not in (4,)]
    # the right camera is 3 ms late, dropped frames 2 and 7 and started one frame later
    right = [(k * interval + 0.003, k) for k in range(1, 12) if k not in (2, 7)]
    stats = PairingStats()
    pairs = list(pair_by_time(left, right, tolerance_s=interval / 2, stats=stats))
    assert [(a[1], b[1]) for a, b in pairs] == [(k, k) for k in (1, 3, 5, 6, 8, 9, 10, 11)]
    assert (stats.pairs, stats.left_unpaired, stats.right_unpaired) == (8, 3, 1)
    assert abs(stats.max_offset_s - 0.003) < 1e-9
    assert "3 left and 1 right frame(s) had no partner" in stats.note()
    # of two right frames within the tolerance the nearer one is paired
    near = list(pair_by_time([(0.0, "a")], [(-0.01, "x"), (0.002, "y")], tolerance_s=0.0167))
    assert [(a[1], b[1]) for a, b in near] == [("a", "y")]
    with pytest.raises(InputError, match="tolerance must be positive"):
        list(pair_by_time(left, right, tolerance_s=0.0))


def _encode_texture(path: Path, crf: int, frames: int = 8) -> None:
    """A random texture moving 3 px a frame, H.264 at ``crf``."""
    rng = np.random.default_rng(1)
    texture = cv2.GaussianBlur(rng.integers(0, 255, (128, 256, 3)).astype(np.uint8), (0, 0), 0.8)
    with av.open(str(path), "w") as c:
        st = c.add_stream("libx264", rate=25)
        st.width, st.height, st.pix_fmt = 128, 96, "yuv420p"
        st.options = {"crf": str(crf)}
        for i in range(frames):
            img = np.ascontiguousarray(texture[16:112, 3 * i : 3 * i + 128])
            for p in st.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                c.mux(p)
        for p in st.encode():
            c.mux(p)


def test_bits_per_pixel_say_how_hard_the_video_was_compressed(tmp_path: Path) -> None:
    from motionstereo.pipeline.run import LOW_BITS_PER_PIXEL, compression_warning

    rates = {}
    for crf in (12, 51):
        path = tmp_path / f"crf{crf}.mp4"
        _encode_texture(path, crf)
        src = open_source(path)
        src.read_all()
        rates[crf] = src.stats.bits_per_pixel(src.size)
        # the packets' bytes: the file less its container's few hundred bytes
        packets = rates[crf] * 8 * 128 * 96 / 8
        assert path.stat().st_size - 2000 < packets <= path.stat().st_size
    assert rates[12] > 1.0 > LOW_BITS_PER_PIXEL > rates[51]
    # an image folder has no bit rate
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((8, 8, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "b.png"), np.zeros((8, 8, 3), np.uint8))
    folder = ImageFolderSource(tmp_path, fps=10)
    folder.read_all()
    assert folder.stats.bits_per_pixel(folder.size) is None
    # the run warns for a hard-compressed textured belt only (a plain belt compresses well)
    assert "bits per pixel" in compression_warning(rates[51], [14.0, 15.0])
    assert compression_warning(rates[51], [2.0, 2.5]) == ""
    # a dim belt whose texture is under the noise's local spread, found textured because its
    # fine detail repeats at the travel, compresses as badly as a bright one
    assert "bits per pixel" in compression_warning(rates[51], [2.0, 2.5], 3)
    assert compression_warning(LOW_BITS_PER_PIXEL * 1.01, [14.0]) == ""
    assert compression_warning(None, [14.0]) == ""
