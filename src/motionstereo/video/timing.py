"""Frame-timing recovery from belt motion: dropped frames, the true frame interval, corrected
times, and resampling to equal spacing.

Recorders drop frames and may rewrite the timestamps of the frames they keep to a nominal rate,
hiding the gaps. The belt does not lie: while its speed varies smoothly, the travel between two
delivered frames is (number of camera intervals between them) x (the local travel per camera
interval). :func:`detect_dropped_frames` finds those integers by iterating a robust local-linear
model of the travel per camera interval (leave-one-out, in camera-frame index) and rounding each
measured travel's ratio to it; frames where the belt is (nearly) stopped or the travel was not
measured are marked not confident (a stopped belt cannot show a drop).

:func:`recover_timing` then decides what the timestamps are worth:

* real timestamps (their gaps agree with the motion): the frame interval is the robust
  least-squares slope of ``t_recorded`` against the camera-frame index, and timestamp gaps
  also reveal drops the motion cannot see (stops);
* rewritten timestamps (uniform although the motion shows drops): the frame interval is the
  nominal one (the recorder's rate is the camera's) unless a belt-speed reference is given, in
  which case it is the travel per camera interval divided by the speed.

Corrected times are ``t0 + interval * capture_index``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from motionstereo.errors import InputError


@dataclass(frozen=True)
class DropDetection:
    """Dropped frames found from belt travel.

    Attributes:
        counts: ``(N,)`` int camera intervals between delivered frame ``i-1`` and ``i``
            (1 = none dropped); ``counts[0] = 0``.
        expected_travel_px: ``(N,)`` model travel per camera interval at each frame, px.
        ratio: ``(N,)`` measured travel / expected (NaN where not measured).
        confident: ``(N,)`` bool, whether the count is backed by a clear measurement.
    """

    counts: np.ndarray
    expected_travel_px: np.ndarray
    ratio: np.ndarray
    confident: np.ndarray

    @property
    def dropped_before(self) -> np.ndarray:
        """``(N,)`` frames dropped just before each delivered frame."""
        return np.maximum(self.counts - 1, 0)

    @property
    def capture_index(self) -> np.ndarray:
        """``(N,)`` index of each delivered frame in the camera's own sequence (0 first)."""
        return np.cumsum(self.counts)


@dataclass(frozen=True)
class TimingResult:
    """Recovered timing of a clip.

    Attributes:
        frame_interval_s: the camera's frame interval, s.
        interval_sigma_s: its standard error (0 when taken from the nominal rate).
        method: ``"timestamps"``, ``"nominal"`` or ``"belt_speed"``.
        timestamps_rewritten: True when the recorded timestamps hide the drops.
        capture_index: ``(N,)`` camera-frame index of each delivered frame.
        dropped_before: ``(N,)`` frames dropped before each delivered frame.
        corrected_t_s: ``(N,)`` corrected frame times, s.
        recorded_t_s: ``(N,)`` the input timestamps, s.
        confident: ``(N,)`` bool, drop count backed by motion or timestamps.
        drops: the motion-based :class:`DropDetection`.
        repeated: ``(N,)`` bool, frames that repeat the previous capture (a recorder filling
            its constant rate: the belt did not move between them although it moved on
            before and after, by a missing interval's worth); such a frame has its
            predecessor's capture index and time (all False where none, or not given).
    """

    frame_interval_s: float
    interval_sigma_s: float
    method: str
    timestamps_rewritten: bool
    capture_index: np.ndarray
    dropped_before: np.ndarray
    corrected_t_s: np.ndarray
    recorded_t_s: np.ndarray
    confident: np.ndarray
    drops: DropDetection
    repeated: np.ndarray | None = None

    @property
    def n_dropped(self) -> int:
        """Total frames dropped."""
        return int(self.dropped_before.sum())

    @property
    def n_repeated(self) -> int:
        """Delivered frames that repeat the previous capture."""
        return 0 if self.repeated is None else int(np.count_nonzero(self.repeated))


def _local_linear(
    x: np.ndarray, y: np.ndarray, w: np.ndarray, half_window: float, *, leave_one_out: bool,
    min_points: int = 3,
) -> np.ndarray:
    """Weighted local-linear fit of ``y(x)`` evaluated at every ``x`` (tricube kernel)."""
    n = len(x)
    out = np.full(n, np.nan)
    # x increases: each fit only looks at the points inside its window (O(N window))
    lo_idx = np.searchsorted(x, x - half_window, side="left")
    hi_idx = np.searchsorted(x, x + half_window, side="right")
    for i in range(n):
        lo, hi = lo_idx[i], hi_idx[i]
        dx = x[lo:hi] - x[i]
        k = np.clip(1 - np.abs(dx / half_window) ** 3, 0, None) ** 3 * w[lo:hi]
        y_w = y[lo:hi]
        if leave_one_out:
            k[i - lo] = 0.0
        s0 = k.sum()
        if s0 <= 1e-12 or np.count_nonzero(k) < min_points:
            continue
        s1, s2 = (k * dx).sum(), (k * dx * dx).sum()
        t0, t1 = (k * y_w).sum(), (k * dx * y_w).sum()
        det = s0 * s2 - s1 * s1
        out[i] = t0 / s0 if abs(det) < 1e-12 * max(s0 * s2, 1e-300) else (s2 * t0 - s1 * t1) / det
    return out


def _local_median(x: np.ndarray, y: np.ndarray, half_window: float) -> np.ndarray:
    """Leave-one-out median of the finite ``y`` within ``half_window`` of each ``x``."""
    out = np.full(len(x), np.nan)
    lo_idx = np.searchsorted(x, x - half_window, side="left")
    hi_idx = np.searchsorted(x, x + half_window, side="right")
    for i in range(len(x)):
        lo, hi = lo_idx[i], hi_idx[i]
        sel = np.isfinite(y[lo:hi])
        sel[i - lo] = False
        if sel.sum() >= 2:
            out[i] = float(np.median(y[lo:hi][sel]))
    return out


def _short_counts(d, ok, counts, window, min_travel_px, drop_bias, max_drop) -> np.ndarray:
    """Interval counts from a nearest-neighbour local-linear model (no opinion: ``counts``)."""
    k = np.cumsum(counts).astype(np.float64) - 0.5 * counts
    per = np.where(ok, d / np.maximum(counts, 1), np.nan)
    w = (ok & np.isfinite(per)).astype(np.float64)
    short = _local_linear(k, np.nan_to_num(per), w, window, leave_one_out=True, min_points=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = d / short
    have = np.isfinite(r) & (short > min_travel_px)
    out = counts.copy()
    out[have] = np.clip(np.floor(r[have] + 0.5 - drop_bias), 1, max_drop + 1).astype(np.int64)
    return out


def detect_dropped_frames(
    travel_px: np.ndarray,
    *,
    valid: np.ndarray | None = None,
    sigma_px: np.ndarray | None = None,
    half_window: float = 6.0,
    max_drop: int = 8,
    drop_bias: float = 0.0,
    short_window: float = 3.5,
    min_travel_px: float = 0.5,
    min_snr: float = 8.0,
    tolerance: float = 0.25,
    iterations: int = 6,
) -> DropDetection:
    """Find frames dropped between delivered frames from the belt travel.

    Args:
        travel_px: ``(N,)`` travel from frame ``i-1`` to ``i`` (entry 0 ignored), px.
        valid: ``(N,)`` bool, which travels were measured (default: finite ones).
        sigma_px: ``(N,)`` travel standard errors (for the stopped-belt test).
        half_window: half-width of the local model, in camera frames.
        max_drop: largest run of consecutive drops considered.
        drop_bias: ratios are rounded as ``floor(ratio + 0.5 - drop_bias)``: a ratio must
            exceed ``n + 0.5 + drop_bias`` to count ``n`` drops (fewer false drops where the
            speed changes abruptly).
        short_window: half-width of the nearest-neighbour second opinion, camera frames.
        min_travel_px: a belt moving less than this per camera interval shows no drops.
        min_snr: the per-interval travel must exceed this many sigmas to be trusted.
        tolerance: a ratio farther than this from an integer is not confident.
        iterations: model/count refinement rounds.

    Returns:
        A :class:`DropDetection`.
    """
    d, ok, sig = _travel_inputs(travel_px, valid, sigma_px)
    n = len(d)
    counts = np.ones(n, dtype=np.int64)
    counts[0] = 0
    expected = np.full(n, np.nan)
    disagree = np.zeros(n, dtype=bool)
    veto = False
    for _ in range(2 * iterations):
        expected, new = _long_model_counts(d, ok, sig, counts, half_window, min_travel_px,
                                           drop_bias, max_drop)
        # second opinion from the nearest neighbours only (adapts to kinks: a restart after a
        # stop, a reversal of the acceleration); where the two disagree the smaller count is
        # kept and flagged
        # (only once the long model has settled, so runs of drops support each other)
        if veto:
            n_short = _short_counts(d, ok, counts, short_window, min_travel_px, drop_bias,
                                    max_drop)
            disagree = ok & (n_short != new)
            disagree[0] = False
            new = np.where(disagree, np.minimum(new, n_short), new).astype(np.int64)
        if np.array_equal(new, counts):
            if veto:
                break
            veto = True
        counts = new
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(ok, d / expected, np.nan)
    confident = _confident_counts(ratio, ok, expected, sig, disagree, min_travel_px=min_travel_px,
                                  min_snr=min_snr, tolerance=tolerance)
    return DropDetection(counts, expected, ratio, confident)


def _travel_inputs(travel_px: np.ndarray, valid: np.ndarray | None,
                   sigma_px: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The travels of :func:`detect_dropped_frames` made ready for the model.

    Args:
        travel_px: ``(N,)`` travel from frame ``i-1`` to ``i`` (entry 0 ignored), px.
        valid: ``(N,)`` bool, which travels were measured (None: the finite ones).
        sigma_px: ``(N,)`` travel standard errors (None: zeros; NaN reads as infinite).

    Returns:
        ``(travel px, measured mask, sigma px)``, each ``(N,)`` float64 / bool; the travels
        negated for a belt running towards -u (the same analysis), entry 0 never measured.

    Raises:
        InputError: fewer than two frames.
    """
    d = np.asarray(travel_px, dtype=np.float64).ravel()
    n = len(d)
    if n < 2:
        raise InputError("need at least two frames to detect dropped frames")
    ok = np.isfinite(d) if valid is None else (np.asarray(valid, bool).ravel() & np.isfinite(d))
    ok[0] = False
    if ok.any() and np.median(d[ok]) < 0:  # a belt running towards -u: same analysis
        d = -d
    sig = (
        np.zeros(n)
        if sigma_px is None
        else np.nan_to_num(
            np.asarray(sigma_px, dtype=np.float64).ravel(), nan=np.inf, posinf=np.inf
        )
    )
    return d, ok, sig


def _long_model_counts(
    d: np.ndarray, ok: np.ndarray, sig: np.ndarray, counts: np.ndarray, half_window: float,
    min_travel_px: float, drop_bias: float, max_drop: int,
) -> tuple[np.ndarray, np.ndarray]:
    """One round of the long (``half_window``) model: the travel per camera interval expected
    at each frame under the current ``counts``, and the counts it implies.

    Args:
        d: ``(N,)`` travels, px (see :func:`_travel_inputs`).
        ok: ``(N,)`` which travels were measured.
        sig: ``(N,)`` their standard errors, px.
        counts: ``(N,)`` the current camera intervals per delivered frame.
        half_window: half-width of the local model, camera frames.
        min_travel_px: a belt moving less than this per interval shows no drops (count 1).
        drop_bias: rounding bias towards fewer drops.
        max_drop: largest run of consecutive drops considered.

    Returns:
        ``(expected travel per interval px, new counts)``, each ``(N,)``.
    """
    # travel per interval sits at the middle of the intervals it spans
    k = np.cumsum(counts).astype(np.float64) - 0.5 * counts
    per = np.where(ok, d / np.maximum(counts, 1), np.nan)
    # robust weights: a travel per interval far from the local (leave-one-out) median is a
    # miscounted interval (a drop not yet found) and must not pull the model
    med = _local_median(k, per, half_window)
    with np.errstate(invalid="ignore"):
        rel = per / med
        close = ((rel >= 0.65) & (rel <= 1.5)) | (np.abs(per - med) <= 3 * sig + 1e-3)
    w = (ok & np.isfinite(med) & close).astype(np.float64)
    expected = _local_linear(k, np.nan_to_num(per), w, half_window, leave_one_out=True)
    # fall back on the median where the weighted fit has no support
    expected = np.where(np.isfinite(expected), expected, med)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = d / expected
    new = counts.copy()
    moving = ok & np.isfinite(ratio) & (expected > min_travel_px)
    # round with a bias towards fewer drops: a speed change the model lags behind (a
    # restart) must not read as a dropped frame
    new[moving] = np.clip(np.floor(ratio[moving] + 0.5 - drop_bias), 1,
                          max_drop + 1).astype(np.int64)
    new[~moving] = 1
    new[0] = 0
    return expected, new


def _confident_counts(
    ratio: np.ndarray, ok: np.ndarray, expected: np.ndarray, sig: np.ndarray,
    disagree: np.ndarray, *, min_travel_px: float, min_snr: float, tolerance: float,
) -> np.ndarray:
    """Which counts a clear measurement backs: a measured travel on a moving belt (above
    ``min_travel_px`` and ``min_snr`` sigmas per interval) whose ratio to the model lies within
    ``tolerance`` of an integer (at least ``1 - tolerance``), where the two models agree.

    Returns:
        ``(N,)`` bool (entry 0 True).
    """
    frac = np.abs(ratio - np.rint(ratio))
    confident = (
        ok
        & np.isfinite(ratio)
        & (expected > min_travel_px)
        & (frac <= tolerance)
        & (ratio >= 1.0 - tolerance)
        & (expected > min_snr * sig)
    )
    confident &= ~disagree
    confident[0] = True
    return confident


def recover_timing(
    recorded_t_s: np.ndarray,
    travel_px: np.ndarray,
    *,
    valid: np.ndarray | None = None,
    sigma_px: np.ndarray | None = None,
    nominal_interval_s: float | None = None,
    belt_speed_px_s: float | None = None,
    rewrite_tolerance: float = 0.02,
    **drop_kwargs: float,
) -> TimingResult:
    """Recover the frame interval, dropped frames and corrected times of a clip.

    Args:
        recorded_t_s: ``(N,)`` timestamps as stored, s (increasing).
        travel_px: ``(N,)`` belt travel from frame ``i-1`` to ``i`` (entry 0 ignored), px.
        valid: ``(N,)`` bool, which travels were measured.
        sigma_px: ``(N,)`` their standard errors.
        nominal_interval_s: the container's nominal frame interval (default: the median
            recorded interval).
        belt_speed_px_s: a known constant belt speed (px/s) to time a clip whose timestamps
            were rewritten; optional.
        rewrite_tolerance: recorded intervals within this fraction of their median count as
            uniform.
        **drop_kwargs: tuning of :func:`detect_dropped_frames`.

    Returns:
        A :class:`TimingResult`.

    Raises:
        InputError: fewer than two frames or non-increasing timestamps.
    """
    t = np.asarray(recorded_t_s, dtype=np.float64).ravel()
    if len(t) < 2:
        raise InputError("need at least two frames to recover timing")
    if len(np.asarray(travel_px).ravel()) != len(t):
        raise InputError("travel and timestamps differ in length")
    dt = np.diff(t)
    if not np.all(dt > 0):
        raise InputError("recorded timestamps must increase")
    drops = detect_dropped_frames(travel_px, valid=valid, sigma_px=sigma_px, **drop_kwargs)
    repeated = repeated_frames(travel_px, drops, valid=valid, sigma_px=sigma_px)
    med = float(np.median(dt))
    nominal = float(nominal_interval_s) if nominal_interval_s else med
    uniform = bool(np.all(np.abs(dt - med) <= rewrite_tolerance * med))
    counts = drops.counts.copy()
    confident = drops.confident.copy()
    motion_drops = int((counts[1:] > 1).sum())
    if not uniform:
        # timestamps carry gaps: integer intervals from them (they also see drops in stops)
        base = float(np.min(dt[dt > 0.5 * med])) if np.any(dt > 0.5 * med) else med
        ts_counts = np.maximum(np.rint(dt / base).astype(np.int64), 1)
        agree = ts_counts == counts[1:]
        # trust the timestamps where the motion could not tell, and where they agree
        counts[1:] = np.where(drops.confident[1:], counts[1:], ts_counts)
        disagree = drops.confident[1:] & ~agree
        counts[1:][disagree] = ts_counts[disagree]
        confident[1:] = True
        k = np.cumsum(counts).astype(np.float64)
        interval, sigma = _robust_slope(k, t)
        method = "timestamps"
        rewritten = False
    else:
        rewritten = motion_drops > 0
        # a constant-rate recorder that repeated a capture: the repeat is that capture
        counts[repeated] = 0
        k = np.cumsum(counts).astype(np.float64)
        if rewritten and belt_speed_px_s:
            per = drops.expected_travel_px[drops.confident & (np.arange(len(t)) > 0)]
            interval = float(np.median(per)) / float(belt_speed_px_s)
            sigma = (
                1.2533 * float(np.std(per)) / math.sqrt(max(len(per), 1)) / float(belt_speed_px_s)
            )
            method = "belt_speed"
        elif rewritten:
            interval, sigma, method = nominal, 0.0, "nominal"
        else:
            interval, sigma = _robust_slope(k, t)
            method = "timestamps"
    corrected = t[0] + interval * (k - k[0])
    return TimingResult(
        frame_interval_s=float(interval),
        interval_sigma_s=float(sigma),
        method=method,
        timestamps_rewritten=rewritten,
        capture_index=(k - k[0]).astype(np.int64),
        dropped_before=np.maximum(counts - 1, 0),
        corrected_t_s=corrected,
        recorded_t_s=t,
        confident=confident,
        drops=drops,
        repeated=repeated,
    )


def repeated_frames(travel_px: np.ndarray, drops: DropDetection, *,
                    valid: np.ndarray | None = None, sigma_px: np.ndarray | None = None,
                    max_share: float = 0.05) -> np.ndarray:
    """Delivered frames that repeat the previous capture.

    A frame repeats its predecessor when the belt did not move between them (less than
    ``max_share`` of the model's travel per interval, and within three sigmas of zero) while
    the model says it moves, and the next frame's travel shows the interval the repeat took
    the place of (a count of two or more): a recorder filling its constant rate. A belt that
    stops is still over several frames and starts again without such a jump.

    Args:
        travel_px: ``(N,)`` travel from frame ``i-1`` to ``i`` (entry 0 ignored), px.
        drops: the :class:`DropDetection` of the same travels.
        valid: ``(N,)`` bool, which travels were measured (default: finite ones).
        sigma_px: ``(N,)`` their standard errors.
        max_share: the largest travel, as a share of the expected one, of a repeat.

    Returns:
        ``(N,)`` bool.
    """
    d, ok, sig = _travel_inputs(travel_px, valid, sigma_px)
    expected = drops.expected_travel_px
    with np.errstate(invalid="ignore"):
        still = ok & (np.abs(d) <= max_share * expected) & (np.abs(d) <= 3 * sig + 1e-3)
        still &= expected > 1.0
    out = np.zeros(len(d), bool)
    out[1:-1] = still[1:-1] & (drops.counts[2:] >= 2) & ok[2:]
    return out


def _robust_slope(k: np.ndarray, t: np.ndarray, iterations: int = 5) -> tuple[float, float]:
    """Huber-weighted least-squares slope of ``t`` against ``k`` and its standard error."""
    w = np.ones_like(t)
    slope, sigma = math.nan, math.inf
    for _ in range(iterations):
        A = np.stack([np.ones_like(k), k], axis=1) * np.sqrt(w)[:, None]
        coef, *_ = np.linalg.lstsq(A, t * np.sqrt(w), rcond=None)
        r = t - (coef[0] + coef[1] * k)
        s = max(1.4826 * float(np.median(np.abs(r))), 1e-9)
        w = np.minimum(1.0, 1.5 * s / np.maximum(np.abs(r), 1e-300))
        slope = float(coef[1])
        dof = max(len(t) - 2, 1)
        s2 = float(np.sum(w * r * r)) / dof
        sxx = float(np.sum(w * (k - np.average(k, weights=w)) ** 2))
        sigma = math.sqrt(s2 / sxx) if sxx > 0 else math.inf
    return slope, sigma


@dataclass(frozen=True)
class Resampling:
    """A uniform time grid and where it falls among the source frames.

    Attributes:
        t_s: ``(M,)`` uniform times, s.
        index: ``(M,)`` source frame at or before each time.
        fraction: ``(M,)`` position between ``index`` and ``index + 1`` (0..1).
        nearest: ``(M,)`` nearest source frame.
    """

    t_s: np.ndarray
    index: np.ndarray
    fraction: np.ndarray
    nearest: np.ndarray

    def interpolate(self, values: np.ndarray) -> np.ndarray:
        """Linearly interpolate per-frame ``(N, ...)`` values onto the grid."""
        v = np.asarray(values, dtype=np.float64)
        i1 = np.minimum(self.index + 1, len(v) - 1)
        f = self.fraction.reshape((-1,) + (1,) * (v.ndim - 1))
        return v[self.index] * (1 - f) + v[i1] * f


def resample_uniform(
    times_s: np.ndarray, *, interval_s: float, t_start_s: float | None = None
) -> Resampling:
    """A grid of equally spaced times over the span of ``times_s``.

    Args:
        times_s: ``(N,)`` increasing (corrected) frame times, s.
        interval_s: grid spacing, s.
        t_start_s: first grid time (default ``times_s[0]``).

    Returns:
        The :class:`Resampling` (use ``nearest`` to pick frames, ``interpolate`` for
        positions or speeds).
    """
    t = np.asarray(times_s, dtype=np.float64).ravel()
    if len(t) < 1 or not interval_s > 0:
        raise InputError("resampling needs frames and a positive interval")
    if np.any(np.diff(t) <= 0):
        raise InputError("times must increase to resample")
    t0 = float(t[0] if t_start_s is None else t_start_s)
    m = math.floor((t[-1] - t0) / interval_s + 1e-9) + 1
    grid = t0 + interval_s * np.arange(max(m, 0))
    idx = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
    i1 = np.minimum(idx + 1, len(t) - 1)
    span = t[i1] - t[idx]
    frac = np.where(span > 0, (grid - t[idx]) / np.where(span > 0, span, 1), 0.0)
    frac = np.clip(frac, 0.0, 1.0)
    nearest = np.where(frac > 0.5, i1, idx)
    return Resampling(grid, idx, frac, nearest)
