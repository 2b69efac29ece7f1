"""Video sources: iterate ``(t_s, frame)`` with real presentation timestamps.

* :class:`PyAVSource` (default): FFmpeg through PyAV; ``t_s`` is the frame's PTS in seconds
  (as stored, not re-derived from a nominal rate, so recorder gaps stay visible). Corrupt
  packets and frames that fail to decode are counted in :attr:`VideoSource.stats` and skipped.
* :class:`OpenCVSource`: ``cv2.VideoCapture`` fallback; timestamps from
  ``CAP_PROP_POS_MSEC``.
* :class:`ImageFolderSource`: a folder of images; timestamps from a sidecar CSV (``frame`` or
  ``file`` column, and ``t_s``), from the file names (:func:`times_from_names`, e.g.
  ``1610000000_123456789_Left.png``) or from a given fps.

Frames are BGR uint8 ``(H, W, 3)`` (OpenCV's order), so they feed ``cv2`` directly.

Unreadable, empty and truncated inputs raise :class:`~motionstereo.errors.InputError` naming
the file; a source that decodes some frames and then hits damage yields what it can and records
the damage in ``stats``.

Example::

    with open_source("clip.mp4") as src:
        for t_s, frame in src:
            ...
        print(src.stats)
"""

from __future__ import annotations

import csv
import math
import re
import warnings
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from motionstereo.errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm")


@dataclass
class DecodeStats:
    """What happened while reading a source.

    Attributes:
        frames: frames yielded.
        corrupt_packets: packets flagged corrupt by the demuxer and skipped.
        corrupt_frames: packets or frames that failed to decode (or frames flagged corrupt)
            and were skipped.
        missing_timestamps: frames without a PTS whose time was derived from the previous one.
        non_monotonic: frames whose timestamp did not increase (skipped).
        errors: the first few error messages, for the log.
        packet_bytes: compressed bytes of the packets decoded (0 for image folders).
    """

    frames: int = 0
    corrupt_packets: int = 0
    corrupt_frames: int = 0
    missing_timestamps: int = 0
    non_monotonic: int = 0
    errors: list[str] = field(default_factory=list)
    packet_bytes: int = 0

    def note(self, message: str) -> None:
        """Remember an error message (the first 20)."""
        if len(self.errors) < 20:
            self.errors.append(message)

    @property
    def damaged(self) -> bool:
        """True when anything was skipped."""
        return bool(self.corrupt_packets or self.corrupt_frames or self.non_monotonic)

    def bits_per_pixel(self, size_px: tuple[int, int] | None) -> float | None:
        """Compressed bits per pixel of the frames read (how hard the recorder compressed:
        about 0.4 for a visually lossless H.264 stream, under 0.08 for a low-bitrate CCTV
        recording); None without packets (an image folder) or frames."""
        if not self.packet_bytes or not self.frames or size_px is None:
            return None
        return 8.0 * self.packet_bytes / (self.frames * size_px[0] * size_px[1])


class VideoSource(ABC):
    """A stream of ``(t_s, frame)``; iterate it (each iteration starts from the beginning).

    Attributes:
        path: the file or folder.
        stats: counts from the latest iteration.
        nominal_fps: the rate the container declares (None when unknown).
        size: ``(width, height)`` in px (None until known).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.stats = DecodeStats()
        self.nominal_fps: float | None = None
        self.size: tuple[int, int] | None = None
        #: ``(start_s, duration_s)`` of the video the container declares (None: unknown)
        self.declared_span_s: tuple[float, float] | None = None

    @abstractmethod
    def _frames(self) -> Iterator[tuple[float, np.ndarray]]:
        """Yield ``(t_s, frame)``; update ``self.stats``."""

    def __iter__(self) -> Iterator[tuple[float, np.ndarray]]:
        self.stats = DecodeStats()
        last = -math.inf
        intervals: list[float] = []
        for t_s, frame in self._frames():
            if not t_s > last:
                self.stats.non_monotonic += 1
                self.stats.note(f"timestamp {t_s:.6f} s does not increase (after {last:.6f})")
                continue
            if math.isfinite(last) and len(intervals) < 1000:
                intervals.append(t_s - last)
            last = t_s
            self.stats.frames += 1
            yield t_s, frame
        if self.stats.frames == 0:
            detail = f" ({self.stats.errors[0]})" if self.stats.errors else ""
            raise InputError(f"no decodable video frames{detail}", self.path)
        if self.stats.damaged:
            warnings.warn(
                f"{self.path}: skipped {self.stats.corrupt_packets} corrupt packet(s), "
                f"{self.stats.corrupt_frames} undecodable frame(s), "
                f"{self.stats.non_monotonic} frame(s) with non-increasing timestamps",
                stacklevel=2,
            )
        declared = getattr(self, "frame_count", None)
        seen = self.stats.frames + self.stats.corrupt_frames + self.stats.non_monotonic
        if declared and seen < declared:
            warnings.warn(
                f"{self.path}: the file declares {declared} frames but only {seen} could be "
                f"read (frames {seen}-{declared - 1} are missing: a truncated or damaged "
                "file); the products cover the frames read",
                stacklevel=2,
            )
        elif not declared and self.declared_span_s is not None:
            # no frame count declared (Matroska, WebM, ...): the declared duration says
            # where the video ends
            interval = (float(np.median(intervals)) if intervals else
                        1.0 / self.nominal_fps if self.nominal_fps else None)
            start_s, duration_s = self.declared_span_s
            if interval and interval > 0:
                short_s = start_s + duration_s - (last + interval)
                missing = round(short_s / interval)
                if short_s > 0.75 * interval and missing >= 1:
                    warnings.warn(
                        f"{self.path}: the file declares {duration_s:.3f} s of video but "
                        f"frames could be read only up to {last - start_s:.3f} s (about "
                        f"{missing} frame(s), {seen}-{seen + missing - 1}, are missing: a "
                        "truncated or damaged file); the products cover the frames read",
                        stacklevel=2,
                    )

    def expect_size(self, size_px: tuple[int, int], whose: str) -> None:  # noqa: B027
        """Frames must be ``size_px`` (width, height), e.g. the camera's.

        A video knows its size before it is read (compare :attr:`size`); an image folder
        checks each image as it is read and names the first that differs from ``whose``
        (e.g. ``"the camera's frames"``).
        """

    def read_all(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """All frames: ``((N,) times_s, [frames])`` (for short clips and tests)."""
        times, frames = [], []
        for t, f in self:
            times.append(t)
            frames.append(f)
        return np.asarray(times, dtype=np.float64), frames

    def close(self) -> None:  # noqa: B027 - optional hook, sources open files per iteration
        """Release resources (nothing to do by default)."""

    def __enter__(self) -> VideoSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_file(path: Path) -> None:
    if not path.exists():
        raise InputError("video file not found", path)
    if path.is_dir():
        raise InputError("is a folder, not a video file (use ImageFolderSource)", path)
    if path.stat().st_size == 0:
        raise InputError("video file is empty", path)


class PyAVSource(VideoSource):
    """PyAV (FFmpeg) decoder with real presentation timestamps.

    Args:
        path: the video file.
        stream_index: which video stream.
        gray: yield ``(H, W)`` uint8 grey frames instead of BGR.
        threads: let FFmpeg decode with frame/slice threads.

    Raises:
        InputError: file missing, empty, not a video, or with no video stream.
    """

    def __init__(
        self, path: str | Path, *, stream_index: int = 0, gray: bool = False,
        threads: bool = True,
    ) -> None:
        super().__init__(path)
        _check_file(self.path)
        import av

        self._av = av
        self.stream_index = int(stream_index)
        self.gray = bool(gray)
        self.threads = bool(threads)
        self.frame_count: int | None = None
        try:
            with av.open(str(self.path)) as container:
                streams = container.streams.video
                if len(streams) <= self.stream_index:
                    raise InputError(
                        f"no video stream #{self.stream_index} ({len(streams)} found)", self.path
                    )
                st = streams[self.stream_index]
                rate = st.base_rate or st.guessed_rate or st.average_rate
                self.nominal_fps = float(rate) if rate else None
                self.size = (int(st.codec_context.width), int(st.codec_context.height))
                self.frame_count = int(st.frames) if st.frames else None
                self.declared_span_s = _declared_span_s(container, st)
        except InputError:
            raise
        except (av.error.FFmpegError, OSError, ValueError) as exc:
            raise InputError(f"not a readable video ({_av_message(exc)})", self.path) from exc

    def _frames(self) -> Iterator[tuple[float, np.ndarray]]:
        av = self._av
        fmt = "gray" if self.gray else "bgr24"
        try:
            container = av.open(str(self.path))
        except (av.error.FFmpegError, OSError) as exc:
            raise InputError(f"not a readable video ({_av_message(exc)})", self.path) from exc
        try:
            stream = container.streams.video[self.stream_index]
            if self.threads:
                stream.thread_type = "AUTO"
            tb = stream.time_base
            interval = 1.0 / self.nominal_fps if self.nominal_fps else 0.04
            last_t: float | None = None
            packets = container.demux(stream)
            while True:
                try:
                    packet = next(packets)
                except StopIteration:
                    break
                except av.error.FFmpegError as exc:
                    # the demuxer itself failed: the rest of the file is unreachable
                    self.stats.corrupt_packets += 1
                    self.stats.note(f"demux: {_av_message(exc)} (file truncated?)")
                    break
                if packet.is_corrupt:
                    self.stats.corrupt_packets += 1
                    self.stats.note(f"corrupt packet at pts {packet.pts}")
                    continue
                self.stats.packet_bytes += int(packet.size or 0)
                try:
                    decoded = packet.decode()
                except av.error.FFmpegError as exc:
                    self.stats.corrupt_frames += 1
                    self.stats.note(f"decode: {_av_message(exc)}")
                    continue
                for frame in decoded:
                    if getattr(frame, "is_corrupt", False):
                        self.stats.corrupt_frames += 1
                        self.stats.note(f"corrupt frame at pts {frame.pts}")
                        continue
                    if frame.pts is not None and tb is not None:
                        t_s = float(frame.pts * tb)
                    elif last_t is not None:
                        self.stats.missing_timestamps += 1
                        t_s = last_t + interval
                    else:
                        self.stats.missing_timestamps += 1
                        t_s = 0.0
                    last_t = t_s
                    img = frame.to_ndarray(format=fmt)
                    if self.size is None:
                        self.size = (img.shape[1], img.shape[0])
                    yield t_s, img
        finally:
            container.close()


def _declared_span_s(container: object, stream: object) -> tuple[float, float] | None:
    """``(start_s, duration_s)`` of a video stream as its container declares them (the
    stream's own, else the container's, in AV_TIME_BASE microseconds); None when unknown."""
    tb = getattr(stream, "time_base", None)
    duration = getattr(stream, "duration", None)
    start = getattr(stream, "start_time", None)
    try:
        if duration is not None and tb is not None:
            span = (float(start * tb) if start is not None else 0.0, float(duration * tb))
        else:
            c_duration = getattr(container, "duration", None)
            if c_duration is None:
                return None
            c_start = getattr(container, "start_time", None)
            span = ((c_start or 0) / 1e6, c_duration / 1e6)
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    return span if all(math.isfinite(v) for v in span) and span[1] > 0 else None


def _av_message(exc: BaseException) -> str:
    msg = getattr(exc, "strerror", None) or str(exc)
    return str(msg).strip() or type(exc).__name__


class OpenCVSource(VideoSource):
    """``cv2.VideoCapture`` fallback; timestamps from ``CAP_PROP_POS_MSEC``.

    Args:
        path: the video file.
        gray: yield grey frames.

    Raises:
        InputError: file missing, empty or not openable.
    """

    def __init__(self, path: str | Path, *, gray: bool = False) -> None:
        super().__init__(path)
        _check_file(self.path)
        self.gray = bool(gray)
        cap = cv2.VideoCapture(str(self.path))
        try:
            if not cap.isOpened():
                raise InputError("OpenCV cannot open this video", self.path)
            fps = cap.get(cv2.CAP_PROP_FPS)
            self.nominal_fps = float(fps) if fps and fps > 0 else None
            w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
            self.size = (w, h) if w > 0 and h > 0 else None
        finally:
            cap.release()

    def _frames(self) -> Iterator[tuple[float, np.ndarray]]:
        cap = cv2.VideoCapture(str(self.path))
        interval = 1.0 / self.nominal_fps if self.nominal_fps else 0.04
        index = 0
        try:
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                msec = cap.get(cv2.CAP_PROP_POS_MSEC)
                if msec is None or not math.isfinite(msec) or (msec <= 0 and index > 0):
                    self.stats.missing_timestamps += 1
                    t_s = index * interval
                else:
                    t_s = msec / 1000.0
                index += 1
                if self.gray and img.ndim == 3:
                    img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
                yield t_s, img
        finally:
            cap.release()


def natural_order(path: Path) -> tuple[tuple[int, int | str], ...]:
    """Sort key that reads digit runs as numbers: ``frame_9`` before ``frame_10``."""
    return tuple((0, int(part)) if part.isdigit() else (1, part)
                 for part in re.split(r"(\d+)", path.name) if part)


_TIME_UNITS_S = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


def compile_name_pattern(pattern: str) -> re.Pattern[str]:
    """Check and compile a file-name time stamp pattern (see :func:`times_from_names`).

    Raises:
        InputError: not a regular expression, or its groups say no time.
    """
    try:
        rx = re.compile(pattern)
    except re.error as exc:
        raise InputError(f"not a regular expression: {pattern!r} ({exc})",
                         "--timestamps-from-names") from exc
    named = set(rx.groupindex)
    if named - set(_TIME_UNITS_S):
        raise InputError(f"named groups must be s, ms, us or ns, got {sorted(named)}",
                         "--timestamps-from-names")
    if not named and rx.groups not in (1, 2):
        raise InputError(f"{pattern!r} needs one group (seconds) or two (seconds, "
                         "nanoseconds), or named groups s/ms/us/ns", "--timestamps-from-names")
    return rx


def times_from_names(names: list[str], pattern: str) -> np.ndarray:
    """Time stamps (s) read from file names; NaN where a name does not match.

    The pattern is searched in each name. Its groups give the time: one group is seconds
    (decimals allowed), two groups are seconds and nanoseconds (e.g. ``(\\d+)_(\\d+)_Left``
    for ``1610000000_123456789_Left.png``), and named groups ``s``, ``ms``, ``us``, ``ns`` are
    added up (``frame_(?P<ms>\\d+)``). Integer parts are summed in integer nanoseconds, so
    epoch times keep their precision.

    Args:
        names: file names.
        pattern: the regular expression.

    Returns:
        ``(N,)`` float64 seconds.

    Raises:
        InputError: a bad pattern, or a matching name whose groups are not numbers.
    """
    rx = compile_name_pattern(pattern)
    units = (list(rx.groupindex.items()) if rx.groupindex
             else [("s", 1), ("ns", 2)][: rx.groups])
    times = np.full(len(names), np.nan)
    for i, name in enumerate(names):
        m = rx.search(name)
        if m is None:
            continue
        total_ns, extra_s = 0, 0.0
        for unit, group in units:
            text = m.group(group)
            if text is None:
                continue
            try:
                if text.isdigit():
                    total_ns += int(text) * round(_TIME_UNITS_S[unit] * 1e9)
                else:
                    extra_s += float(text) * _TIME_UNITS_S[unit]
            except ValueError as exc:
                raise InputError(f"time stamp {text!r} in {name!r} is not a number",
                                 "--timestamps-from-names") from exc
        times[i] = total_ns / 1e9 + extra_s
    return times


class ImageFolderSource(VideoSource):
    """Images of a folder in time order, timed by a sidecar CSV, their names or ``fps``.

    Whatever gives the times, the images are read in time order.

    Args:
        folder: the folder.
        fps: frame rate for ``t_s = index / fps``, images in name order (digit runs read
            as numbers, :func:`natural_order`).
        timestamps_csv: CSV with a ``t_s`` column and either ``file`` (image name) or
            ``frame`` (index in name order). Default: ``timestamps.csv`` in the folder when it
            exists and no other timing is given.
        timestamps_from_names: a regular expression that reads the time from each name (see
            :func:`times_from_names`); images whose names do not match are left out (counted
            in a warning when read), so one pattern picks the left camera out of a shared folder.
        gray: yield grey frames.

    Raises:
        InputError: folder missing or without images, no timing or two timings given, a bad
            CSV or pattern, two images with one time stamp.
    """

    def __init__(
        self,
        folder: str | Path,
        *,
        fps: float | None = None,
        timestamps_csv: str | Path | None = None,
        timestamps_from_names: str | None = None,
        gray: bool = False,
    ) -> None:
        super().__init__(folder)
        if not self.path.is_dir():
            raise InputError("image folder not found", self.path)
        if fps is not None and not (math.isfinite(fps) and fps > 0):
            raise InputError(f"fps must be a positive number of frames per second, got {fps}",
                             self.path)
        given = [name for name, value in (("--fps", fps), ("a timestamps CSV", timestamps_csv),
                                          ("--timestamps-from-names", timestamps_from_names))
                 if value is not None]
        if len(given) > 1:
            raise InputError(f"give one timing for an image folder, not {' and '.join(given)}",
                             self.path)
        self.files = sorted((p for p in self.path.iterdir()
                             if p.suffix.lower() in IMAGE_SUFFIXES), key=natural_order)
        if not self.files:
            raise InputError("no images in folder", self.path)
        self.gray = bool(gray)
        csv_path = Path(timestamps_csv) if timestamps_csv is not None else None
        sidecar = self.path / "timestamps.csv"
        if not given and sidecar.is_file():
            csv_path = sidecar
        self.timing_notes: list[str] = []
        if given and csv_path is None and sidecar.is_file():
            self.timing_notes.append(f"{sidecar.name} in the folder not used: timing from "
                                     f"{given[0]}")
        if timestamps_from_names is not None:
            self.times_s = self._times_from_names(timestamps_from_names)
        elif csv_path is not None:
            self.times_s = self._read_csv(csv_path)
        elif fps is not None:
            self.times_s = np.arange(len(self.files)) / float(fps)
        else:
            raise InputError("image folder needs a timing: --fps, --timestamps-from-names REGEX "
                             "or a timestamps.csv (columns file,t_s) in the folder", self.path)
        from_csv = timestamps_from_names is None and csv_path is not None
        self._sort_by_time(csv_path if from_csv else self.path)
        if fps is not None:
            self.nominal_fps = float(fps)
        else:
            d = np.diff(self.times_s)
            d = d[np.isfinite(d) & (d > 0)]
            self.nominal_fps = float(1.0 / np.median(d)) if d.size else None

    def _times_from_names(self, pattern: str) -> np.ndarray:
        names = [p.name for p in self.files]
        times = times_from_names(names, pattern)
        keep = np.isfinite(times)
        if not keep.any():
            raise InputError(f"no image name matches {pattern!r} (e.g. {names[0]!r})", self.path)
        if not keep.all():
            self.timing_notes.append(f"{int((~keep).sum())} image(s) whose names do not match "
                            f"{pattern!r} left out (e.g. {names[int(np.argmin(keep))]!r})")
        self.files = [f for f, k in zip(self.files, keep, strict=True) if k]
        return times[keep]

    def _sort_by_time(self, source: Path) -> None:
        """Order the images by their time stamps; two with one time stamp are an error.

        Args:
            source: what gave the time stamps (the folder, or its CSV), named in the error.
        """
        order = np.argsort(self.times_s, kind="stable")
        self.files = [self.files[i] for i in order]
        self.times_s = self.times_s[order]
        same = np.flatnonzero(np.diff(self.times_s) == 0)
        if same.size:
            i = int(same[0])
            raise InputError(f"{self.files[i].name} and {self.files[i + 1].name} have the same "
                             f"time stamp", source)

    def _read_csv(self, path: Path) -> np.ndarray:
        if not path.is_file():
            raise InputError("timestamps CSV not found", path)
        times = np.full(len(self.files), np.nan)
        names = {p.name: i for i, p in enumerate(self.files)}
        try:
            with open(path, newline="") as fh:
                reader = csv.DictReader(fh)
                cols = set(reader.fieldnames or [])
                if "t_s" not in cols or not ({"file", "frame"} & cols):
                    raise InputError("needs columns t_s and file or frame", path)
                for line, row in enumerate(reader, start=2):
                    try:
                        t = float(row["t_s"])
                        if "file" in cols and row.get("file"):
                            if row["file"] not in names:
                                continue
                            i = names[row["file"]]
                        else:
                            i = int(row["frame"])
                    except KeyError:
                        raise InputError(f"line {line}: no file name (and no frame column)",
                                         path) from None
                    except (TypeError, ValueError) as exc:
                        raise InputError(f"line {line}: bad value ({exc})", path) from exc
                    if not math.isfinite(t):
                        raise InputError(f"line {line}: t_s must be a finite number of "
                                         f"seconds, got {row['t_s']!r}", path)
                    if 0 <= i < len(times):
                        times[i] = t
        except (UnicodeDecodeError, csv.Error) as exc:
            raise InputError(f"not a readable CSV ({exc})", path) from exc
        missing = int(np.isnan(times).sum())
        if missing:
            raise InputError(f"no timestamp for {missing} of {len(times)} images", path)
        return times

    def _frames(self) -> Iterator[tuple[float, np.ndarray]]:
        for note in self.timing_notes:
            warnings.warn(f"{self.path}: {note}", stacklevel=3)
        flag = cv2.IMREAD_GRAYSCALE if self.gray else cv2.IMREAD_COLOR
        for t_s, p in zip(self.times_s, self.files, strict=True):
            img = cv2.imread(str(p), flag)
            if img is None:
                self.stats.corrupt_frames += 1
                self.stats.note(f"unreadable image {p.name}")
                continue
            if self.size is None:
                self.size = (img.shape[1], img.shape[0])
            elif (img.shape[1], img.shape[0]) != tuple(self.size):
                raise InputError(f"image {p.name} is {img.shape[1]}x{img.shape[0]}, "
                                 f"{self._size_whose} are {self.size[0]}x{self.size[1]}",
                                 self.path)
            yield float(t_s), img

    _size_whose = "the folder's images"

    def expect_size(self, size_px: tuple[int, int], whose: str) -> None:
        """Every image must be ``size_px``; the first that is not is named (see
        :meth:`VideoSource.expect_size`)."""
        self.size = (int(size_px[0]), int(size_px[1]))
        self._size_whose = whose


@dataclass(frozen=True)
class FolderTiming:
    """How the frames of an image folder are timed (all None: a ``timestamps.csv`` inside).

    Attributes:
        fps: ``t_s = index / fps``, images in name order.
        timestamps_from_names: a pattern for :func:`times_from_names`.
        timestamps_csv: a CSV file (see :class:`ImageFolderSource`).
    """

    fps: float | None = None
    timestamps_from_names: str | None = None
    timestamps_csv: str | None = None

    def as_kwargs(self) -> dict[str, float | str | None]:
        """Keyword arguments of :func:`open_source`."""
        return {"fps": self.fps, "timestamps_from_names": self.timestamps_from_names,
                "timestamps_csv": self.timestamps_csv}


def open_source(
    path: str | Path,
    *,
    backend: str = "auto",
    fps: float | None = None,
    timestamps_csv: str | Path | None = None,
    timestamps_from_names: str | None = None,
    gray: bool = False,
) -> VideoSource:
    """Open a video file or an image folder.

    Args:
        path: video file or folder of images.
        backend: ``"auto"`` (PyAV, falling back to OpenCV), ``"pyav"``, ``"opencv"``.
        fps: for image folders: ``t_s = index / fps``.
        timestamps_csv: for image folders.
        timestamps_from_names: for image folders (see :func:`times_from_names`).
        gray: yield grey frames.

    Returns:
        A :class:`VideoSource`.

    Raises:
        InputError: the input cannot be read by any backend, or a folder's timing is given
            for a video file (whose frames carry their own time stamps).
    """
    p = Path(path)
    if p.is_dir():
        return ImageFolderSource(p, fps=fps, timestamps_csv=timestamps_csv,
                                 timestamps_from_names=timestamps_from_names, gray=gray)
    if fps is not None or timestamps_csv is not None or timestamps_from_names is not None:
        raise InputError("--fps, --timestamps-from-names and a timestamps CSV are for image "
                         "folders; a video file's frames carry their own time stamps", p)
    if backend == "pyav":
        return PyAVSource(p, gray=gray)
    if backend == "opencv":
        return OpenCVSource(p, gray=gray)
    if backend != "auto":
        raise InputError(f"unknown video backend {backend!r} (auto, pyav, opencv)")
    try:
        return PyAVSource(p, gray=gray)
    except ImportError:
        return OpenCVSource(p, gray=gray)
    except InputError as first:
        _check_file(p)
        try:
            return OpenCVSource(p, gray=gray)
        except InputError:
            raise first from None
