"""Kalman filter on belt position and speed.

State ``x = [p, v, p_prev]``: belt position ``p`` (px along +u of the aligned image, 0 at the
first frame), speed ``v`` (px/s) and the position at the previous frame, so a frame-to-frame
travel ``p - p_prev`` is an exact linear measurement (``H = [1, 0, -1]``) and an absolute
position (ArUco markers) is another (``H = [1, 0, 0]``). The process is white acceleration.

Stops and restarts: a sudden stop is a huge acceleration, which a fixed-noise filter would
treat as an outlier (gating) or follow only slowly. Here an innovation beyond ``gate_sigmas``
standard deviations is taken as a manoeuvre: the process noise of that step is inflated just
enough to make the innovation plausible, and the measurement is used. Measurements that are not
``ok`` are skipped and the filter predicts through the frame, its uncertainty growing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from motionstereo.motion.estimate import TravelEstimate
from motionstereo.video.timing import TimingResult, recover_timing


@dataclass(frozen=True)
class BeltState:
    """The tracker's belief after one frame.

    Attributes:
        t_s: time of the frame, s.
        position_px: belt position, px (0 at the first frame).
        speed_px_s: belt speed, px/s.
        travel_px: travel since the previous frame, px.
        position_sigma_px: standard deviation of ``position_px``.
        speed_sigma_px_s: standard deviation of ``speed_px_s``.
        travel_sigma_px: standard deviation of ``travel_px``.
        measured: whether a measurement was used for this frame (False: prediction only).
        source: the measurement's source, or ``"predicted"``.
        manoeuvre: True when this frame's innovation was taken as a change of speed.
        px_per_mm: scale of the aligned image (NaN when unknown).
    """

    t_s: float
    position_px: float
    speed_px_s: float
    travel_px: float
    position_sigma_px: float
    speed_sigma_px_s: float
    travel_sigma_px: float
    measured: bool
    source: str
    manoeuvre: bool = False
    px_per_mm: float = math.nan

    @property
    def position_mm(self) -> float:
        """Belt position, mm (NaN without ``px_per_mm``)."""
        return self.position_px / self.px_per_mm

    @property
    def speed_mm_s(self) -> float:
        """Belt speed, mm/s (NaN without ``px_per_mm``)."""
        return self.speed_px_s / self.px_per_mm

    @property
    def travel_mm(self) -> float:
        """Travel since the previous frame, mm (NaN without ``px_per_mm``)."""
        return self.travel_px / self.px_per_mm


_H_TRAVEL = np.array([1.0, 0.0, -1.0])
_H_POSITION = np.array([1.0, 0.0, 0.0])


class BeltTracker:
    """Streaming Kalman filter on belt position and speed.

    Args:
        px_per_mm: scale of the aligned image, for the mm outputs.
        accel_noise_px_s2: white-acceleration spectral density (std of the speed change per
            sqrt(second)), px/s^1.5; small for a belt that runs smoothly.
        initial_speed_px_s: prior speed (0 if unknown).
        initial_speed_sigma_px_s: prior speed standard deviation (large if unknown).
        gate_sigmas: innovations beyond this many sigmas are taken as a manoeuvre.
        max_boost: cap on the process-noise inflation factor of one step.
        min_sigma_px: floor on a measurement's standard deviation (estimators can be
            over-confident).
        keep_history: keep every frame's state (:attr:`history`) and the smoother's record
            (:meth:`smoothed`); False for a live tracker over a long clip, whose memory then
            stays flat (about 0.7 KB a frame otherwise).

    Example::

        tracker = BeltTracker(px_per_mm=1.5)
        for t_s, estimate in stream:           # estimate: TravelEstimate or None
            state = tracker.step(t_s, estimate)
    """

    def __init__(
        self,
        *,
        px_per_mm: float = math.nan,
        accel_noise_px_s2: float = 20.0,
        initial_speed_px_s: float = 0.0,
        initial_speed_sigma_px_s: float = 1e4,
        gate_sigmas: float = 4.0,
        max_boost: float = 1e8,
        min_sigma_px: float = 0.005,
        keep_history: bool = True,
    ) -> None:
        self.px_per_mm = float(px_per_mm)
        self.keep_history = bool(keep_history)
        self.q = float(accel_noise_px_s2) ** 2
        self.gate_sigmas = float(gate_sigmas)
        self.max_boost = float(max_boost)
        self.min_sigma_px = float(min_sigma_px)
        self._v0 = float(initial_speed_px_s)
        self._sv0 = float(initial_speed_sigma_px_s)
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.t_s: float | None = None
        self.history: list[BeltState] = []
        # (F, x_pred, P_pred, x_post, P_post) per step, for the RTS smoother
        self._steps: list[tuple] = []

    @property
    def started(self) -> bool:
        """Whether the first frame has been seen."""
        return self.x is not None

    def _predict(self, dt: float, boost: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        assert self.x is not None and self.P is not None
        F = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
        Q = np.zeros((3, 3))
        q = self.q * boost
        Q[0, 0] = q * dt**3 / 3
        Q[0, 1] = Q[1, 0] = q * dt**2 / 2
        Q[1, 1] = q * dt
        return F @ self.x, F @ self.P @ F.T + Q

    def step(
        self,
        t_s: float,
        estimate: TravelEstimate | None = None,
        *,
        position_px: float | None = None,
        position_sigma_px: float | None = None,
    ) -> BeltState:
        """Advance to a new frame at ``t_s`` and fuse its measurement(s).

        Args:
            t_s: frame time, s (strictly increasing; use corrected times when frames were
                dropped).
            estimate: travel since the previous frame; skipped when None or not ``ok``.
            position_px: an absolute belt position (e.g. from markers, same origin as the
                tracker: the first frame is 0); optional.
            position_sigma_px: its standard deviation.

        Returns:
            The :class:`BeltState` for this frame (also appended to :attr:`history`).
        """
        t_s = float(t_s)
        if self.x is None:
            self.x = np.array([0.0, self._v0, 0.0])
            self.P = np.diag([0.0, self._sv0**2, 0.0])
            self.t_s = t_s
            if position_px is not None and position_sigma_px is not None:
                self.x[0] = self.x[2] = float(position_px)
            state = self._state(t_s, 0.0, measured=False, source="start")
            if self.keep_history:
                self.history.append(state)
                self._steps.append((None, None, None, self.x.copy(), self.P.copy()))
            return state
        assert self.t_s is not None
        dt = t_s - self.t_s
        if not dt > 0:
            raise ValueError(f"frame times must increase: {t_s} after {self.t_s}")
        measurements: list[tuple[np.ndarray, float, float]] = []
        source = "predicted"
        if estimate is not None and estimate.ok and math.isfinite(estimate.travel_px):
            sig = max(float(estimate.sigma_px), self.min_sigma_px)
            measurements.append((_H_TRAVEL, float(estimate.travel_px), sig * sig))
            source = estimate.source
        if position_px is not None and position_sigma_px is not None \
                and math.isfinite(position_px):
            sig = max(float(position_sigma_px), self.min_sigma_px)
            measurements.append((_H_POSITION, float(position_px), sig * sig))
            source = "markers" if source == "predicted" else f"{source}+markers"
        x, P = self._predict(dt)
        boost_used = 1.0
        manoeuvre = False
        if measurements:
            # manoeuvre test on the first measurement's innovation
            H, z, r = measurements[0]
            y = z - float(H @ x)
            S = float(H @ P @ H) + r
            if y * y > self.gate_sigmas**2 * S:
                # inflate the process noise just enough to explain the innovation
                _, P1 = self._predict(dt, boost=2.0)
                dS = float(H @ (P1 - P) @ H)  # S grows linearly with the boost
                boost = 1.0 + (y * y - S) / max(dS, 1e-300)
                boost = min(max(boost, 1.0), self.max_boost)
                x, P = self._predict(dt, boost=boost)
                boost_used = boost
                manoeuvre = True
            for H, z, r in measurements:
                S = float(H @ P @ H) + r
                K = (P @ H) / S
                x = x + K * (z - float(H @ x))
                P = P - np.outer(K, H @ P)
                P = 0.5 * (P + P.T)
            if manoeuvre:
                # after a sudden change the best speed is the mean over the last interval; the
                # linear model would extrapolate the jump (a stop would read as reversing)
                v_prior = float(self.x[1])
                v_new = float(x[0] - x[2]) / dt
                var_v = float(_H_TRAVEL @ P @ _H_TRAVEL) / dt**2 + (0.5 * (v_new - v_prior)) ** 2
                x = x.copy()
                x[1] = v_new
                P = P.copy()
                P[1, :] = 0.0
                P[:, 1] = 0.0
                P[1, 1] = var_v
        F = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
        if self.keep_history:
            x_pred, P_pred = self._predict(dt, boost=boost_used)
            self._steps.append((F, x_pred, P_pred, x.copy(), P.copy()))
        self.x, self.P, self.t_s = x, P, t_s
        state = self._state(t_s, dt, measured=bool(measurements), source=source,
                            manoeuvre=manoeuvre)
        if self.keep_history:
            self.history.append(state)
        return state

    def _state(self, t_s: float, dt: float, *, measured: bool, source: str,
               manoeuvre: bool = False) -> BeltState:
        assert self.x is not None and self.P is not None
        P = self.P
        var_travel = float(_H_TRAVEL @ P @ _H_TRAVEL)
        return BeltState(
            t_s=t_s,
            position_px=float(self.x[0]),
            speed_px_s=float(self.x[1]),
            travel_px=float(self.x[0] - self.x[2]),
            position_sigma_px=math.sqrt(max(P[0, 0], 0.0)),
            speed_sigma_px_s=math.sqrt(max(P[1, 1], 0.0)),
            travel_sigma_px=math.sqrt(max(var_travel, 0.0)),
            measured=measured,
            source=source,
            manoeuvre=manoeuvre,
            px_per_mm=self.px_per_mm,
        )


    def smoothed(self) -> list[BeltState]:
        """Rauch-Tung-Striebel smoothed states of every frame so far (batch use: every
        estimate then benefits from the later measurements too; the first frame's speed is no
        longer the prior).

        Returns:
            One :class:`BeltState` per frame, like :attr:`history`.

        Raises:
            RuntimeError: a tracker made with ``keep_history=False``.
        """
        if not self.keep_history:
            raise RuntimeError("BeltTracker(keep_history=False) keeps nothing to smooth")
        n = len(self._steps)
        if n == 0:
            return []
        xs = [st[3].copy() for st in self._steps]
        Ps = [st[4].copy() for st in self._steps]
        for k in range(n - 2, -1, -1):
            F, x_pred, P_pred, _, _ = self._steps[k + 1]
            C = Ps[k] @ F.T @ np.linalg.pinv(P_pred)
            xs[k] = xs[k] + C @ (xs[k + 1] - x_pred)
            Ps[k] = Ps[k] + C @ (Ps[k + 1] - P_pred) @ C.T
        out = []
        saved_x, saved_P = self.x, self.P
        try:
            for k, h in enumerate(self.history):
                self.x, self.P = xs[k], 0.5 * (Ps[k] + Ps[k].T)
                out.append(self._state(h.t_s, 0.0, measured=h.measured, source=h.source,
                                       manoeuvre=h.manoeuvre))
        finally:
            self.x, self.P = saved_x, saved_P
        if n > 1:  # frame 0 has no previous frame: no travel
            out[0] = replace(out[0], travel_px=0.0, travel_sigma_px=0.0)
        return out


def track(
    times_s: np.ndarray,
    estimates: list[TravelEstimate | None],
    **tracker_kwargs: float,
) -> list[BeltState]:
    """Run a :class:`BeltTracker` over a whole sequence.

    Args:
        times_s: ``(N,)`` frame times, s.
        estimates: ``N`` travels; entry ``i`` is from frame ``i-1`` to ``i`` (entry 0 ignored).
        **tracker_kwargs: keyword arguments of :class:`BeltTracker`.

    Returns:
        ``N`` states.
    """
    tracker = BeltTracker(**tracker_kwargs)
    out = []
    for i, t in enumerate(np.asarray(times_s, dtype=np.float64)):
        out.append(tracker.step(float(t), estimates[i] if i > 0 else None))
    return out


def recover_and_smooth(
    recorded_t_s: np.ndarray,
    estimates: list[TravelEstimate | None],
    *,
    px_per_mm: float = math.nan,
    nominal_interval_s: float | None = None,
    belt_speed_px_s: float | None = None,
) -> tuple[TimingResult, list[BeltState]]:
    """Frame-timing recovery, then the RTS-smoothed belt track on the corrected times.

    Args:
        recorded_t_s: ``(N,)`` timestamps as stored, s.
        estimates: ``N`` travels; entry ``i`` is from frame ``i-1`` to ``i``.
        px_per_mm: aligned scale, for the states' mm properties.
        nominal_interval_s: the container's nominal frame interval, if known.
        belt_speed_px_s: a known constant belt speed, for clips with rewritten timestamps.

    Returns:
        ``(timing, states)``: the :class:`~motionstereo.video.timing.TimingResult` and one
        smoothed :class:`BeltState` per frame (a repeated capture's is its predecessor's).
    """
    travel = np.array([e.travel_px if e is not None and e.ok else np.nan for e in estimates])
    sigma = np.array([e.sigma_px if e is not None and e.ok else np.inf for e in estimates])
    timing = recover_timing(np.asarray(recorded_t_s, dtype=np.float64), travel,
                            valid=np.isfinite(travel), sigma_px=sigma,
                            nominal_interval_s=nominal_interval_s,
                            belt_speed_px_s=belt_speed_px_s)
    repeated = (np.zeros(len(estimates), bool) if timing.repeated is None
                else np.asarray(timing.repeated, bool))
    tracker = BeltTracker(px_per_mm=px_per_mm)
    for t, e, again in zip(timing.corrected_t_s, estimates, repeated, strict=True):
        if not again:  # a repeated capture is its predecessor: no step of its own
            tracker.step(float(t), e)
    states = iter(tracker.smoothed())
    out: list[BeltState] = []
    for again in repeated:
        out.append(out[-1] if again and out else next(states))
    return timing, out
