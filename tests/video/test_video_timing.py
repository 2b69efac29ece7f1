"""Frame-timing recovery: dropped frames from belt motion, frame interval, resampling."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.video.timing import detect_dropped_frames, recover_timing, resample_uniform

KEYFRAMES = np.array([[0.0, 180.0], [0.8, 206.0], [1.5, 163.0], [1.8, 0.0], [2.5, 0.0],
                      [2.9, 155.0], [4.0, 190.0]])  # px/s, the sea preset's profile


def _clip(seed: int, *, fps: float = 25.0, n_cap: int = 110, p_drop: float = 0.06,
          max_burst: int = 2, noise_px: float = 0.03):
    """Belt positions of a camera at ``fps``; a recorder that drops frames."""
    rng = np.random.default_rng(seed)
    tc = np.arange(n_cap) / fps
    tt = np.linspace(0, n_cap / fps, 100_001)
    v = np.interp(tt, KEYFRAMES[:, 0], KEYFRAMES[:, 1])
    p = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(tt))])
    pos = np.interp(tc, tt, p)
    keep, run = [0], 0
    for k in range(1, n_cap):
        if run < max_burst and rng.random() < p_drop:
            run += 1
            continue
        keep.append(k)
        run = 0
    keep = np.array(keep)
    travel = np.concatenate([[np.nan], np.diff(pos[keep])]) + rng.normal(0, noise_px, len(keep))
    counts = np.concatenate([[0], np.diff(keep)])
    moving = np.concatenate([[True], np.interp(tc[keep[1:]], tt, v) > 20.0])
    return keep, travel, counts, moving


def test_drops_found_with_rewritten_timestamps() -> None:
    found = total = false = rewritten = 0
    for seed in range(8):
        keep, travel, counts, moving = _clip(seed)
        t_rec = np.arange(len(keep)) / 25.0  # rewritten to the nominal rate
        r = recover_timing(t_rec, travel, sigma_px=np.full(len(keep), 0.03))
        assert r.frame_interval_s == pytest.approx(0.04, rel=1e-9)
        rewritten += r.timestamps_rewritten
        truth = counts - 1
        truth[0] = 0
        seen = moving & (truth > 0)  # a stopped belt cannot show a drop
        total += int(seen.sum())
        found += int((r.dropped_before[seen] == truth[seen]).sum())
        false += int(((r.dropped_before > 0) & (truth == 0)).sum())
        # corrected intervals follow the camera's clock wherever the belt moved
        ok = r.confident[1:]
        np.testing.assert_allclose(np.diff(r.corrected_t_s)[ok], np.diff(keep)[ok] / 25.0,
                                   atol=1e-9)
    assert total > 20 and rewritten >= 6
    assert found / total >= 0.99, (found, total)
    assert false == 0


def test_repeated_captures_are_found_and_given_their_predecessors_time() -> None:
    """A constant-rate recorder that repeats a capture in place of the next one (a DVR
    filling its rate): the repeat shows no travel, the next frame two intervals'. The
    repeats must be named and timed as the capture they repeat, the lost capture counted as
    dropped, and the clip's stop (the profile halts the belt for 0.7 s) not read as repeats."""
    for seed in range(4):
        keep, travel, _, moving = _clip(seed, p_drop=0.0)
        repeats = [i for i in range(5, len(keep) - 1, 9) if moving[i] and moving[i + 1]
                   and travel[i] > 2.0]
        travel = travel.copy()
        for i in repeats:
            travel[i + 1] += travel[i]
            travel[i] = np.random.default_rng(i).normal(0, 0.03)
        r = recover_timing(np.arange(len(keep)) / 25.0, travel,
                           sigma_px=np.full(len(keep), 0.03))
        assert len(repeats) >= 6
        assert np.flatnonzero(r.repeated).tolist() == repeats, seed
        assert r.n_repeated == len(repeats)
        for i in repeats:
            assert r.corrected_t_s[i] == pytest.approx(r.corrected_t_s[i - 1], abs=1e-9)
            assert r.dropped_before[i + 1] == 1 and r.dropped_before[i] == 0
        # every other frame keeps its capture time: the repeats do not shift the clock
        others = ~r.repeated
        np.testing.assert_allclose(r.corrected_t_s[others], keep[others] / 25.0, atol=1e-9)


def test_no_drops_reported_on_a_clean_clip() -> None:
    for seed in range(4):
        keep, travel, _, _ = _clip(seed, p_drop=0.0)
        r = recover_timing(np.arange(len(keep)) / 25.0, travel)
        assert r.n_dropped == 0 and not r.timestamps_rewritten
        assert r.frame_interval_s == pytest.approx(0.04, rel=1e-6)


def test_true_interval_from_real_timestamps_off_nominal() -> None:
    # a camera at 24.6 fps whose container claims 25: timestamps are real, with gaps
    fps = 24.6
    keep, travel, _, _ = _clip(3, fps=fps)
    rng = np.random.default_rng(9)
    t_rec = keep / fps + rng.normal(0, 0.002, len(keep))  # timestamp jitter
    r = recover_timing(t_rec, travel, nominal_interval_s=0.04)
    assert r.method == "timestamps" and not r.timestamps_rewritten
    assert abs(r.frame_interval_s * fps - 1) < 0.005
    np.testing.assert_array_equal(r.capture_index, keep - keep[0])


def test_interval_from_a_known_belt_speed() -> None:
    # constant speed 150 px/s, camera at 24 fps, timestamps rewritten to 25 fps
    n, fps = 80, 24.0
    rng = np.random.default_rng(2)
    keep = np.sort(rng.choice(np.arange(1, 95), n - 1, replace=False))
    keep = np.concatenate([[0], keep])
    travel = np.concatenate([[np.nan], np.diff(keep) * 150.0 / fps]) + rng.normal(0, 0.02, n)
    r = recover_timing(np.arange(n) / 25.0, travel, belt_speed_px_s=150.0)
    assert r.method == "belt_speed"
    assert abs(r.frame_interval_s * fps - 1) < 0.005


def test_detector_edge_cases() -> None:
    d = detect_dropped_frames(np.array([np.nan, 5.0, 5.0, 10.0, 5.0, 5.0, 5.0, 15.0, 5.0, 5.0]))
    np.testing.assert_array_equal(d.dropped_before, [0, 0, 0, 1, 0, 0, 0, 2, 0, 0])
    stopped = detect_dropped_frames(np.array([np.nan] + [0.01] * 9))
    assert stopped.dropped_before.sum() == 0 and not stopped.confident[1:].any()
    with pytest.raises(InputError):
        recover_timing(np.array([0.0, 0.0, 0.1]), np.array([np.nan, 1.0, 1.0]))


def test_resample_uniform() -> None:
    t = np.array([0.0, 0.04, 0.12, 0.16, 0.28])
    r = resample_uniform(t, interval_s=0.04)
    np.testing.assert_allclose(r.t_s, np.arange(8) * 0.04)
    np.testing.assert_array_equal(r.index, [0, 1, 1, 2, 3, 3, 3, 4])
    pos = t * 100.0
    np.testing.assert_allclose(r.interpolate(pos), r.t_s * 100.0)
    assert r.nearest[2] in (1, 2)


def test_reversed_belt_and_sigma_gate() -> None:
    _, travel, counts, moving = _clip(5)
    truth = np.maximum(counts - 1, 0)
    r = detect_dropped_frames(-travel)
    seen = moving & (truth > 0)
    assert np.mean(r.dropped_before[seen] == truth[seen]) >= 0.99
    # travels no better than their noise are never trusted
    noisy = detect_dropped_frames(travel, sigma_px=np.full(len(travel), 5.0))
    assert not noisy.confident[1:].any()
