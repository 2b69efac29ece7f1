"""FIFO frame buffer that waits until the belt has moved the target baseline.

Every aligned frame enters with its tracked belt position; when the newest frame is at least
the target travel past an earlier one, a :class:`StereoPair` is emitted with the newest frame
as the left image (belt points have moved to larger u, so disparity is positive).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from motionstereo.errors import InputError


@dataclass(frozen=True)
class BufferedFrame:
    """One aligned frame waiting in the buffer.

    Attributes:
        index: frame index in the clip.
        t_s: corrected frame time, s.
        image: ``(H, W[, 3])`` aligned frame.
        foreground: ``(H, W)`` bool, True on objects.
        position_px: tracked belt position (aligned px along +u).
        position_sigma_px: its standard deviation (a running sum of independent travels:
            the odometer's, whose variance grows frame by frame).
        fields: an interlaced frame's raw image and the belt's travel between its fields
            (aligned px) at which ``image`` was woven (NaN: no speed was known yet, the
            image is its first field's alone), for a second weave once its pair's heights
            are known; None for a progressive frame.
        markers: ``(H, W)`` bool, printed belt markers the segmenter had called objects
            (belt in ``foreground``, proven belt: they move with it); None when none.
    """

    index: int
    t_s: float
    image: np.ndarray
    foreground: np.ndarray
    position_px: float
    position_sigma_px: float
    fields: tuple[np.ndarray, float] | None = None
    markers: np.ndarray | None = None


@dataclass(frozen=True)
class StereoPair:
    """A motion-stereo pair: ``left`` is the later frame.

    Attributes:
        left, right: the two buffered frames.
        travel_px: belt travel from right to left, aligned px (> 0).
        travel_sigma_px: its standard deviation.
        cross_shift_px: how far ``right`` was moved across the belt onto ``left``'s rows
            (0: not moved).
        travel_scatter_px: per-frame scatter of the measured travels beyond their sigmas
            that widened ``travel_sigma_px`` (0: none; see :mod:`motionstereo.motion.
            scatter`).
        between: up to two frames between ``right`` and ``left`` (none: the two are
            adjacent), each a second, shorter baseline with the same later frame: a real
            object's height is the same at all of them, an encoder's displaced block of
            belt texture is not (:mod:`motionstereo.pipeline.phantoms`).
    """

    left: BufferedFrame
    right: BufferedFrame
    travel_px: float
    travel_sigma_px: float
    cross_shift_px: float = 0.0
    travel_scatter_px: float = 0.0
    between: tuple[BufferedFrame, ...] = ()

    def travel_from(self, frame: BufferedFrame) -> float:
        """Belt travel from ``frame`` (one of :attr:`between`) to ``left``, px."""
        return self.left.position_px - frame.position_px


#: the second baselines of a pair (:attr:`StereoPair.between`) are the frames between the
#: pair's nearest these shares of its travel (lab-sd's pairs span three frames: both frames
#: between; a block an encoder displaced in one frame changes height at one or both)
BETWEEN_SHARES = (1 / 3, 2 / 3)


class FrameBuffer:
    """Bounded FIFO of aligned frames that emits pairs at the target travel.

    Args:
        target_travel_px: the baseline, as belt travel in aligned pixels.
        tolerance: a pair is emitted once the travel reaches ``target * (1 - tolerance)``
            (measured travel scatters around the nominal value); of the frames that qualify,
            the one whose travel is closest to the target is used.
        max_frames: frames kept at most (older ones are dropped; a belt that crawls below
            ``target / max_frames`` px per frame emits nothing, by design).
        min_new_travel_px: a frame completes a pair only if the belt moved at least this
            far since the last pair's later frame: a frame taken while the belt stood
            still, or a recorder's repeat of the previous capture, would make the last
            pair again (a belt stopped for a minute: 1800 copies of one view, each matched
            and counted). Such frames are listed in :attr:`unmoved_frames`.
    """

    def __init__(
        self, target_travel_px: float, *, tolerance: float = 0.05, max_frames: int = 64,
        min_new_travel_px: float = 0.5,
    ) -> None:
        if not target_travel_px > 0:
            raise InputError(f"target travel must be > 0 px, got {target_travel_px}")
        if not 0 <= tolerance < 0.5:
            raise InputError(f"tolerance must be in [0, 0.5), got {tolerance}")
        self.target_travel_px = float(target_travel_px)
        self.tolerance = float(tolerance)
        self.min_new_travel_px = float(min_new_travel_px)
        self._frames: deque[BufferedFrame] = deque(maxlen=int(max_frames))
        self._last_left: BufferedFrame | None = None
        #: indices of the frames that completed no pair because the belt had not moved
        #: ``min_new_travel_px`` since the last pair's later frame
        self.unmoved_frames: list[int] = []

    def __len__(self) -> int:
        return len(self._frames)

    def push(self, frame: BufferedFrame) -> StereoPair | None:
        """Add the newest frame; return the pair it completes, if any."""
        if self._frames and frame.position_px < self._frames[-1].position_px - 1e3:
            self._frames.clear()  # the belt position was reset (a cut in the video)
            self._last_left = None
        self._frames.append(frame)
        threshold = self.target_travel_px * (1.0 - self.tolerance)
        best: BufferedFrame | None = None
        for earlier in list(self._frames)[:-1]:
            travel = frame.position_px - earlier.position_px
            if travel >= threshold and (
                best is None
                or abs(travel - self.target_travel_px)
                < abs(frame.position_px - best.position_px - self.target_travel_px)
            ):
                best = earlier
        if best is None:
            return None
        last = self._last_left
        if last is not None and frame.position_px - last.position_px < self.min_new_travel_px:
            self.unmoved_frames.append(frame.index)
            return None
        self._last_left = frame
        while self._frames and self._frames[0].index < best.index:
            self._frames.popleft()
        # the positions are running sums of independent travels: the later one's variance
        # holds the earlier one's, so the travel between them has the difference (adding
        # the two counted every travel before the earlier frame, twice: on oblique-sd the
        # 16 unmeasured frames before the box came into view gave each later pair 1885 px)
        sigma = math.sqrt(max(frame.position_sigma_px ** 2 - best.position_sigma_px ** 2, 0.0))
        travel = frame.position_px - best.position_px
        inside = list(self._frames)[1:-1]
        between: list[BufferedFrame] = []
        for share in BETWEEN_SHARES if inside else ():
            near = min(inside, key=lambda f: abs(frame.position_px - f.position_px
                                                 - share * travel))
            if all(near is not b for b in between):
                between.append(near)
        return StereoPair(frame, best, travel, sigma, between=tuple(between))

    @property
    def pending_travel_px(self) -> float:
        """Travel between the oldest and newest buffered frames (0 with fewer than two)."""
        if len(self._frames) < 2:
            return 0.0
        return self._frames[-1].position_px - self._frames[0].position_px
