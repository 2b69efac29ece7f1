"""Interlaced video: told from the belt's motion between a frame's two fields, and undone.

Analogue CCTV and many DVR archives are interlaced: a frame's even rows (the top field) and
its odd rows (the bottom field) are exposed half a frame interval apart. Over a moving belt
the two fields disagree by half a frame's travel, which no stereo model holds: on the lab
rig at 320x180 px per field a pyramid read 27.7 mm p95 height error (4.7 progressive) and
5 mm long, without a word.

The test is physical, not a comb filter: each field is made a whole frame (its missing
rows interpolated, :func:`field_frame`) and the belt's shift from a frame's first-exposed
field to its other field is measured against the shift to the next frame's same field
(phase correlation over the belt's part of the image). A progressive frame's two fields
agree (ratio 0), an interlaced one's lie half a frame's travel apart, forward for the field
exposed first (ratio +1/2 for the top field first, -1/2 for the bottom field first, as
measured from the top field). A belt that does not move cannot tell, and says so.

A run then makes each frame whole at its first field's instant: motion and segmentation
on the first field (made a whole frame), the frame matched with its second field moved back
along the belt (:class:`~motionstereo.belt.fields.FieldWeaver`), and each pair matched again
with its frames' second fields moved back by each point's own travel (its height's).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.video.source import VideoSource

#: what a run may be told about its video (``--interlace``)
INTERLACE_MODES = ("auto", "progressive", "top-first", "bottom-first")
#: the field ratio beyond which a frame's fields are taken to be half an interval apart
FIELD_RATIO_THRESHOLD = 0.25
#: a frame pair whose belt moved less than this (px) cannot tell interlaced from progressive
MIN_FRAME_SHIFT_PX = 2.0
#: frame pairs whose belt moved that a detection wants (it stops there) ...
DETECTION_PAIRS = 15
#: ... and the most frames it reads from the clip's start to find them (a belt that starts
#: stopped: 10 s at 30 fps)
DETECTION_MAX_FRAMES = 300


def field_frame(frame: np.ndarray, parity: int) -> np.ndarray:
    """One field of a frame made a whole frame: the field's rows kept, the others
    interpolated between their neighbours (the 4-tap half-sample kernel
    ``(-1, 9, 9, -1) / 16``, two taps at the borders).

    Args:
        frame: ``(H, W)`` or ``(H, W, C)`` image (uint8 or float), ``H >= 2``.
        parity: 0 keeps the even rows (the top field), 1 the odd rows (the bottom field).

    Returns:
        The whole frame, shape and dtype of ``frame``.
    """
    if parity not in (0, 1):
        raise InputError(f"field parity must be 0 (top) or 1 (bottom), got {parity!r}")
    img = np.asarray(frame)
    if img.ndim not in (2, 3) or img.shape[0] < 2:
        raise InputError(f"a field needs an (H, W) or (H, W, C) frame of 2 rows or more, got "
                         f"shape {img.shape}")
    rows = img.astype(np.float32)
    h = rows.shape[0]
    out = rows.copy()
    missing = np.arange(1 - parity, h, 2)
    above, below = np.clip(missing - 1, 0, h - 1), np.clip(missing + 1, 0, h - 1)
    # a border row has one field neighbour: that neighbour is copied
    above = np.where(missing - 1 < 0, below, above)
    below = np.where(missing + 1 > h - 1, above, below)
    linear = 0.5 * (rows[above] + rows[below])
    far_above, far_below = missing - 3, missing + 3
    inner = (far_above >= 0) & (far_below <= h - 1)
    cubic = (9.0 * (rows[above[inner]] + rows[below[inner]])
             - rows[far_above[inner]] - rows[far_below[inner]]) / 16.0
    linear[inner] = cubic
    out[missing] = linear
    if np.issubdtype(img.dtype, np.integer):
        info = np.iinfo(img.dtype)
        return np.clip(np.rint(out), info.min, info.max).astype(img.dtype)
    return out.astype(img.dtype)


@dataclass(frozen=True)
class InterlaceDetection:
    """What the fields of a clip's first frames say.

    Attributes:
        order: ``"top-first"``, ``"bottom-first"``, ``"progressive"``, or None when the belt
            moved too little to tell.
        field_ratio: median over the frames of the shift from the top field to the bottom
            field over the shift to the next frame's top field (projected on it): 0 for a
            progressive frame, +0.5 top field first, -0.5 bottom field first; None when no
            frame could tell.
        frames_used: frame pairs whose belt moved enough (:data:`MIN_FRAME_SHIFT_PX`).
        frame_shift_px: their median shift between consecutive frames, px.
    """

    order: str | None
    field_ratio: float | None
    frames_used: int
    frame_shift_px: float | None

    def to_dict(self) -> dict[str, object]:
        """The detection as ``summary.json`` records it."""
        return {"detected": self.order,
                "field_ratio": None if self.field_ratio is None else round(self.field_ratio, 3),
                "frames_used": self.frames_used,
                "frame_shift_px": (None if self.frame_shift_px is None
                                   else round(self.frame_shift_px, 2))}


def _gray_crop(frame: np.ndarray, region: tuple[int, int, int, int] | None) -> np.ndarray:
    img = np.asarray(frame)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if region is not None:
        x, y, w, h = region
        if y % 2:  # the crop's first row must be a top-field row: start it a row higher
            y, h = y - 1, h + 1
        img = img[y : y + h, x : x + w]
    return img


def _shift_px(a: np.ndarray, b: np.ndarray, window: np.ndarray) -> np.ndarray:
    (dx, dy), _ = cv2.phaseCorrelate(a, b, window)
    return np.array([dx, dy])


def detect_interlace(frames: Iterable[np.ndarray], *,
                     region: tuple[int, int, int, int] | None = None) -> InterlaceDetection:
    """Whether a clip's frames are interlaced, and which field is exposed first.

    Args:
        frames: the clip's frames in order (``(H, W)`` grey or ``(H, W, 3)`` BGR), read
            until :data:`DETECTION_PAIRS` consecutive frames have moved, at most
            :data:`DETECTION_MAX_FRAMES` (a belt that starts stopped is waited for).
        region: ``(x, y, w, h)`` of the raw image to look at (the belt's part: still
            surroundings would pull the correlation to zero), None: the whole frame.

    Returns:
        An :class:`InterlaceDetection`; ``order`` None when no consecutive frames moved
        :data:`MIN_FRAME_SHIFT_PX` or more.
    """
    ratios: list[float] = []
    shifts: list[float] = []
    window, last = None, None
    for index, frame in enumerate(frames):
        if index >= DETECTION_MAX_FRAMES or len(ratios) >= DETECTION_PAIRS:
            break
        gray = _gray_crop(frame, region).astype(np.float32)
        if min(gray.shape) < 16:
            raise InputError(f"the region to test for interlacing is {gray.shape[1]}x"
                             f"{gray.shape[0]} px: too small")
        if window is None:
            window = cv2.createHanningWindow(gray.shape[::-1], cv2.CV_32F)
        top = field_frame(gray, 0)
        if last is not None:
            frame_shift = _shift_px(last[0], top, window)
            size = float(np.hypot(*frame_shift))
            if size >= MIN_FRAME_SHIFT_PX:  # (the bottom field made whole only then)
                field_shift = _shift_px(last[0], field_frame(last[1], 1), window)
                ratios.append(float(field_shift @ frame_shift) / size**2)
                shifts.append(size)
        last = (top, gray)
    if not ratios:
        return InterlaceDetection(None, None, 0, None)
    ratio = float(np.median(ratios))
    if abs(ratio) < FIELD_RATIO_THRESHOLD:
        order = "progressive"
    else:
        order = "top-first" if ratio > 0 else "bottom-first"
    return InterlaceDetection(order, ratio, len(ratios), float(np.median(shifts)))


@dataclass(frozen=True)
class InterlaceDecision:
    """How a run reads its video's fields.

    Attributes:
        mode: what the run was told (:data:`INTERLACE_MODES`).
        used: ``"progressive"`` (frames as they are), ``"top-first"`` or ``"bottom-first"``
            (each frame's first field, :class:`FirstFieldSource`).
        detection: what the clip's first frames said (None: not looked at).
        field_offset_s: the second field's exposure after the first's, s (half the frame
            interval; None for progressive frames).
        warning: set when the frames contradict what the run was told.
        woven: the second field is woven in (False: each frame is its first field alone,
            :class:`FirstFieldSource`).
    """

    mode: str
    used: str
    detection: InterlaceDetection | None
    field_offset_s: float | None = None
    warning: str | None = None
    woven: bool = True

    def to_dict(self) -> dict[str, object]:
        """``summary.json``'s ``video_interlace``."""
        record: dict[str, object] = {"mode": self.mode, "used": self.used}
        if self.detection is not None:
            record.update(self.detection.to_dict())
        if self.field_offset_s is not None:
            record["field_offset_s"] = round(self.field_offset_s, 6)
            record["frames_from"] = ("both fields, the second moved back along the belt, "
                                     "each pair's again by its heights"
                                     if self.woven else "the first field alone, made whole")
        return record

    @property
    def undetermined(self) -> str | None:
        """Set (what to say) when ``auto`` could not tell the fields apart: the belt moved
        less than :data:`MIN_FRAME_SHIFT_PX` a frame in every frame the detection read, and
        the clip is read as progressive, which an interlaced clip whose belt starts later is
        not."""
        if self.mode != "auto" or self.detection is None or self.detection.order is not None:
            return None
        return (f"whether the video is interlaced could not be told: its belt moved less than "
                f"{MIN_FRAME_SHIFT_PX:g} px a frame in the first {DETECTION_MAX_FRAMES} frames "
                "(or all of them); it was read as progressive (if it is interlaced, rerun with "
                "--interlace top-first or bottom-first)")

    @property
    def note(self) -> str | None:
        """One line for the run's notes when the video was read field by field."""
        if self.used == "progressive":
            return None
        how = "detected" if self.mode == "auto" else "as told (--interlace)"
        head = f"interlaced video ({self.used.replace('-', ' field ')}, {how}): each frame "
        if not self.woven:
            return head + ("is its first field alone, made whole (half the vertical "
                           "resolution)")
        return head + ("was made whole at its first field's instant, the second field moved "
                       f"back by the belt's travel over {1e3 * (self.field_offset_s or 0):.1f} "
                       "ms, then each pair's by each point's own travel (its height's) once "
                       "matched, and matched again")


def decide_interlace(source: VideoSource, mode: str = "auto", *,
                     region: tuple[int, int, int, int] | None = None) -> InterlaceDecision:
    """How a run reads its video's fields, given what it was told.

    ``auto`` looks at the first frames (:func:`detect_interlace`) and follows them; a clip
    whose belt did not move there is read as progressive. A mode given explicitly is obeyed,
    and a contradiction from the frames is a warning.

    Args:
        source: the video.
        mode: one of :data:`INTERLACE_MODES`.
        region: the raw image's part to look at (see :func:`detect_interlace`).

    Returns:
        The decision; its ``field_offset_s`` is half the declared frame interval (else half
        the first frames' median interval).
    """
    if mode not in INTERLACE_MODES:
        raise InputError(f"interlace must be one of {', '.join(INTERLACE_MODES)}, got {mode!r}")
    times: list[float] = []

    def frames() -> Iterator[np.ndarray]:
        for t_s, frame in source:
            times.append(t_s)
            yield frame

    with warnings.catch_warnings():  # a damaged file's warnings come with the run's pass
        warnings.simplefilter("ignore")
        detection = detect_interlace(frames(), region=region)
    found = detection.order
    warning = None
    if mode == "auto":
        used = found if found in ("top-first", "bottom-first") else "progressive"
    else:
        used = mode
        if found is not None and found != mode:
            warning = (f"{source.path}: told --interlace {mode}, but its first frames read "
                       f"{found} (field ratio {detection.field_ratio:+.2f}: 0 progressive, "
                       "+0.5 top field first, -0.5 bottom field first); --interlace auto "
                       "follows the frames")
    offset = None
    if used != "progressive":
        if source.nominal_fps:
            offset = 0.5 / float(source.nominal_fps)
        elif len(times) >= 2:
            offset = 0.5 * float(np.median(np.diff(times)))
        else:
            raise InputError("an interlaced clip needs its frame rate (the container "
                             "declares none and too few frames were read)", source.path)
    return InterlaceDecision(mode, used, detection, offset, warning)


def raw_region(map_x: np.ndarray, map_y: np.ndarray, image_size: tuple[int, int]
               ) -> tuple[int, int, int, int] | None:
    """The raw image's box ``(x, y, w, h)`` that an aligned region samples (its remap maps),
    clipped to the image; None when it samples no pixel of it."""
    width, height = int(image_size[0]), int(image_size[1])
    inside = ((map_x >= 0) & (map_x <= width - 1) & (map_y >= 0) & (map_y <= height - 1))
    if not inside.any():
        return None
    xs, ys = map_x[inside], map_y[inside]
    x0, y0 = int(np.floor(xs.min())), int(np.floor(ys.min()))
    x1, y1 = int(np.ceil(xs.max())) + 1, int(np.ceil(ys.max())) + 1
    return x0, y0, min(x1, width) - x0, min(y1, height) - y0


class FirstFieldSource(VideoSource):
    """A video source whose frames are each their first-exposed field made whole
    (:func:`field_frame`): a progressive camera of half the vertical resolution, each frame
    at its own instant. For the commands that do not weave the fields (``run-binocular``,
    ``belt-motion``).

    Args:
        source: the interlaced source (its time stamps, counts and size are kept).
        order: ``"top-first"`` or ``"bottom-first"``.
    """

    def __init__(self, source: VideoSource, order: str) -> None:
        if order not in ("top-first", "bottom-first"):
            raise InputError(f"a field order is top-first or bottom-first, got {order!r}")
        super().__init__(source.path)
        self.source = source
        self.parity = 0 if order == "top-first" else 1
        self.nominal_fps = source.nominal_fps
        self.size = source.size
        self.declared_span_s = source.declared_span_s
        for name in ("frame_count", "files"):
            if hasattr(source, name):
                setattr(self, name, getattr(source, name))

    def _frames(self) -> Iterator[tuple[float, np.ndarray]]:
        for t_s, frame in self.source:
            yield t_s, field_frame(frame, self.parity)

    def __iter__(self) -> Iterator[tuple[float, np.ndarray]]:
        # the wrapped source checks the time stamps and counts the frames
        self.stats = self.source.stats
        for item in self._frames():
            self.stats = self.source.stats
            yield item

    def expect_size(self, size_px: tuple[int, int], whose: str) -> None:
        """As the wrapped source's."""
        self.source.expect_size(size_px, whose)

    def close(self) -> None:
        """Close the wrapped source."""
        self.source.close()


def first_fields(source: VideoSource, mode: str = "auto", *,
                 region: tuple[int, int, int, int] | None = None
                 ) -> tuple[VideoSource, InterlaceDecision]:
    """``source`` as a command that does not weave fields reads it: an interlaced clip's
    frames each their first field made whole (:class:`FirstFieldSource`), a progressive
    clip's as they are (see :func:`decide_interlace` for ``mode`` and ``region``)."""
    decision = decide_interlace(source, mode, region=region)
    if decision.used == "progressive":
        return source, decision
    return FirstFieldSource(source, decision.used), replace(decision, woven=False)
