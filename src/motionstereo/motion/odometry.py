"""Belt odometry: the belt position as the running sum of measured frame-to-frame travels.

A stereo baseline is the belt travel between two frames, so it should be the sum of the
measured travels in between: unbiased, with an error that grows like a random walk. The causal
Kalman position (:class:`~motionstereo.motion.tracker.BeltTracker`) is not: its constant-speed
model lags behind every deceleration and acceleration (on the `sea` preset it read a stop ramp
5-20 % short), and the more so the less it trusts its measurements. The odometer uses the
tracker only to bridge frames without a usable measurement.

It also gives the belt speed over each interval for the rolling-shutter correction, allowing
for frames the recorder dropped: with timestamps rewritten to a nominal rate, the travel
across a gap is ``k`` times the usual travel in one nominal interval, which a naive
``travel / dt`` would read as ``k`` times the speed (and shear the frame ``k`` times too much).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class OdometryState:
    """The odometer after one frame.

    Attributes:
        position_px: accumulated belt travel since the first frame, aligned px.
        position_sigma_px: its standard deviation (measurement sigmas added in quadrature).
        speed_px_s: belt speed over the last interval, px per second of real time (0 at the
            first frame).
        intervals: frame intervals the last travel spanned (2 or more: the recorder dropped
            frames before this one).
        speed_known: False at the first frame, whose speed nothing has measured yet.
    """

    position_px: float
    position_sigma_px: float
    speed_px_s: float
    intervals: int
    speed_known: bool


class BeltOdometry:
    """Running sum of frame-to-frame belt travel, and the speed over each interval.

    Args:
        steady_tolerance: the last two per-interval travels must agree within this fraction
            for a gap to be inferred (no gap is inferred while the belt changes speed fast).
        gap_tolerance: a travel within this fraction of an integer ``k >= 2`` times the
            steady travel is taken as spanning ``k`` intervals.
        min_travel_px: below this steady travel per interval no gap is inferred (a crawling
            belt tells nothing about timing).
        max_gap: most intervals one travel may span.
    """

    def __init__(
        self,
        *,
        steady_tolerance: float = 0.1,
        gap_tolerance: float = 0.15,
        min_travel_px: float = 1.0,
        max_gap: int = 4,
    ) -> None:
        self.steady_tolerance = float(steady_tolerance)
        self.gap_tolerance = float(gap_tolerance)
        self.min_travel_px = float(min_travel_px)
        self.max_gap = int(max_gap)
        self._position = 0.0
        self._variance = 0.0
        self._recent: deque[float] = deque(maxlen=2)
        self._frames = 0

    def step(self, dt_s: float, travel_px: float, sigma_px: float) -> OdometryState:
        """Add one frame.

        Args:
            dt_s: recorded time since the previous frame, s (ignored at the first frame).
            travel_px: travel since the previous frame (a measurement, or the tracker's
                prediction where the measurement failed); ignored at the first frame.
            sigma_px: its standard deviation.

        Returns:
            The :class:`OdometryState` of this frame.
        """
        self._frames += 1
        if self._frames == 1:
            return OdometryState(0.0, 0.0, 0.0, 1, False)
        travel = float(travel_px)
        if not math.isfinite(travel):
            raise ValueError(f"travel must be finite, got {travel_px}")
        self._position += travel
        self._variance += float(sigma_px) ** 2
        k = self.intervals(travel)
        self._recent.append(travel / k)
        speed = travel / (k * dt_s) if dt_s > 0 else 0.0
        return OdometryState(self._position, math.sqrt(self._variance), speed, k, True)

    def intervals(self, travel_px: float) -> int:
        """Frame intervals a travel spans, judged against the recent steady travel."""
        if len(self._recent) < 2:
            return 1
        a, b = self._recent
        ref = 0.5 * (a + b)
        if abs(ref) < self.min_travel_px or abs(a - b) > self.steady_tolerance * abs(ref):
            return 1
        ratio = travel_px / ref
        k = round(ratio)
        if 2 <= k <= self.max_gap and abs(ratio - k) <= self.gap_tolerance * k:
            return int(k)
        return 1
