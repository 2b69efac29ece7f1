"""How far the measured per-frame belt travels scatter beyond their own uncertainty.

Each frame's travel comes with a formal sigma from its own fit (0.001 px for the dense
tracker on lab-sd). A belt moves smoothly, so the speeds of consecutive frames differ by
little more than those sigmas allow; on a clean rendered clip they do (lab-sd: 1.6 times).
In a video compressed at a low bit rate the encoder moves the belt's texture by its own
quantised motion vectors: each frame's travel is off by a few hundredths of a pixel, the
speeds of consecutive frames differ by 30-60 times their sigmas (CRF 32), and the errors of
a pair's frames share their sign (the drift is the encoder's, common to the frames it
chains; 9 of 11 negative on lab-sd at CRF 32), so a pair's travel is off by the sum of its
frames' errors while its formal sigma says 0.002 px.

:class:`TravelScatter` keeps the last frames' speeds and says, for each new pair, how much
per-frame scatter the sigmas do not explain (the root mean square difference of
consecutive speeds, without jumps far beyond the median one: a genuine speed change does
not count); the pipeline widens a pair's travel sigma by that scatter and a common bias as
large (:data:`BIAS_SHARE`), times its frames (errors taken as fully correlated).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

#: consecutive-speed differences kept (frames; about a second of video)
SCATTER_WINDOW = 30
#: the scatter counts only when it exceeds the sigmas by this factor (the dense tracker on
#: the clean lab-sd: up to 5 over a few frames; lab-sd at CRF 24: 23; docs/results.md,
#: 2026-12-21, phantom objects and overconfident travel)
MIN_SCATTER_RATIO = 8.0
#: a difference of consecutive speeds this many times the median one is a change of the
#: belt's speed, not scatter (left out)
_JUMP_FACTOR = 10.0
#: the part of a compressed video's per-frame travel error common to all frames (its mean),
#: as a share of their scatter: lab-sd at CRF 24, 28, 32: 0.94, 0.90, 1.18; the scatter
#: cannot show it, so a pair's travel sigma allows for one this large (docs/results.md)
BIAS_SHARE = 1.0


class TravelScatter:
    """Running check of the measured per-frame travels against their sigmas.

    Args:
        window: consecutive-speed differences kept.
        min_ratio: the observed scatter must exceed the sigmas' by this factor to count.
    """

    def __init__(self, window: int = SCATTER_WINDOW,
                 min_ratio: float = MIN_SCATTER_RATIO) -> None:
        self.min_ratio = float(min_ratio)
        self._diffs: deque[float] = deque(maxlen=int(window))
        self._expected: deque[float] = deque(maxlen=int(window))
        self._dt: deque[float] = deque(maxlen=int(window))
        self._last: tuple[float, float] | None = None  # (speed px/s, its sigma)
        self._source = ""  # the estimator of the last speed
        #: the largest ratio of observed to expected scatter seen so far
        self.max_ratio = 0.0

    def add(self, dt_s: float, travel_px: float | None, sigma_px: float | None,
            source: str = "") -> None:
        """One frame's measured travel since the previous frame, by the estimator
        ``source`` (None: not measured, which breaks the chain of consecutive speeds; so
        does a change of estimator, whose biases differ: on the clean lab-sd the keypoints'
        first travel and the dense tracker's differ by 15 of the tracker's sigmas)."""
        if travel_px is None or sigma_px is None or not dt_s > 0 \
                or not (math.isfinite(travel_px) and math.isfinite(sigma_px)):
            self._last = None
            return
        speed, sigma = travel_px / dt_s, sigma_px / dt_s
        if self._last is not None and source == self._source:
            self._diffs.append(abs(speed - self._last[0]))
            self._expected.append(math.hypot(sigma, self._last[1]) / math.sqrt(2.0))
            self._dt.append(dt_s)
        self._last, self._source = (speed, sigma), source

    def excess_px(self) -> float:
        """Per-frame travel scatter (px, one standard deviation) the sigmas do not explain;
        0 while the speeds agree within ``min_ratio`` times their sigmas (one difference
        is enough to tell: a Gaussian one beyond 8 sigmas is practically never seen), or
        before two consecutive speeds of one estimator."""
        if not self._diffs:
            return 0.0
        diffs = np.asarray(self._diffs)
        # root mean square, without what jumps far beyond the median (a speed change): the
        # encoder's errors come in runs of frames, which a median would not see
        kept = diffs[diffs <= _JUMP_FACTOR * max(float(np.median(diffs)), 1e-12)]
        observed = float(np.sqrt(np.mean(kept ** 2)) / math.sqrt(2.0))
        expected = float(np.median(self._expected))
        ratio = observed / expected if expected > 0 else math.inf
        self.max_ratio = max(self.max_ratio, ratio)
        if not ratio > self.min_ratio:
            return 0.0
        excess = math.sqrt(max(observed ** 2 - expected ** 2, 0.0))  # px / s
        return excess * float(np.median(self._dt))
