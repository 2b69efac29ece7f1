"""Rolling-shutter model, correction and line-time estimation."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.belt.rolling_shutter import (
    correct_rolling_shutter,
    estimate_line_time,
    exposure_time_offsets,
    rolling_shutter_displacement,
    row_exposure_times,
)
from motionstereo.motion.bands import band_travels
from tests.helpers.motion_synth import periodic_texture, quantize

H, W, PAD = 180, 320, 48


def _row_shifted(spec: np.ndarray, shift_per_row: np.ndarray) -> np.ndarray:
    """The texture with row r translated by ``shift_per_row[r]`` along +u (exact, Fourier)."""
    img = np.real(np.fft.ifft2(spec))
    f = np.fft.fftfreq(img.shape[1])[None, :]
    rows = np.fft.fft(img, axis=1) * np.exp(-2j * np.pi * f * shift_per_row[:, None])
    return np.real(np.fft.ifft(rows, axis=1)) + 128.0


def _band_offsets(a: np.ndarray, b: np.ndarray, n_bands: int = 6) -> np.ndarray:
    """u-offset of ``b`` relative to ``a`` in horizontal bands (direct alignment)."""
    travel, _, _ = band_travels(a, b, n_bands=n_bands, margin_px=PAD)
    assert np.all(np.isfinite(travel))
    return travel


def test_exposure_times_and_published_model() -> None:
    t = row_exposure_times(1.0, 4, 1e-4, exposure_s=2e-3)
    np.testing.assert_allclose(t, 1.0 + 1e-3 + np.arange(4) * 1e-4)
    dt = exposure_time_offsets(5, 1e-4, reference_row=2)
    np.testing.assert_allclose(dt[:, 0], [-2e-4, -1e-4, 0, 1e-4, 2e-4])
    # x_g = x_r + rho (v / b) cos(theta): rho = rows before the reference, b = 1 / L
    du, dv = rolling_shutter_displacement(dt, 300.0, theta_rad=np.pi / 6)
    rho = 2 - np.arange(5)
    np.testing.assert_allclose(du[:, 0], rho * 300.0 * 1e-4 * np.cos(np.pi / 6))
    np.testing.assert_allclose(dv[:, 0], rho * 300.0 * 1e-4 * np.sin(np.pi / 6))


def test_correction_removes_the_row_dependent_shear() -> None:
    spec = periodic_texture((H, W + 2 * PAD), seed=3)
    v_px_s, L = 180.0, 44.4e-6  # the sea preset: ~1.4 px of shear over 180 rows
    v_px_s *= 4  # make it clearly visible: ~5.8 px
    s0 = 10.0
    rows = np.arange(H)
    rs = quantize(_row_shifted(spec, s0 + v_px_s * L * rows), noise=0.5)
    gs = quantize(_row_shifted(spec, np.full(H, s0)), noise=0.5)
    before = _band_offsets(gs, rs)
    assert np.ptp(before) > 4.0  # sheared
    corrected = correct_rolling_shutter(rs, exposure_time_offsets(H, L), v_px_s)
    after = _band_offsets(gs, corrected)
    assert np.max(np.abs(after)) < 0.05, after
    # a general (per-pixel) time map takes the iterative path and agrees
    dt_map = np.broadcast_to(exposure_time_offsets(H, L), (H, W + 2 * PAD)).copy()
    dt_map[:, :1] += 1e-12  # not exactly row-constant
    corrected2 = correct_rolling_shutter(rs, dt_map, v_px_s)
    assert np.max(np.abs(_band_offsets(gs, corrected2))) < 0.05


def test_line_time_from_shear_under_acceleration() -> None:
    spec = periodic_texture((H, W + 2 * PAD), seed=8)
    L, T = 60e-6, 0.04
    rows = np.arange(H)

    def pos(t):  # px: speed oscillating between ~60 and ~540 px/s
        return 300.0 * t - 60.0 * np.cos(2 * np.pi * 1.0 * t) / (2 * np.pi * 1.0) * 4

    frames = [quantize(_row_shifted(spec, pos(k * T + rows * L)), noise=0.5) for k in range(9)]
    D, S = [], []
    for k in range(len(frames) - 1):
        travel, sigma, band_rows = band_travels(
            frames[k], frames[k + 1], n_bands=6, margin_px=PAD,
            initial_px=pos((k + 1) * T) - pos(k * T))
        D.append(travel)
        S.append(sigma)
    D = np.array(D)
    est = estimate_line_time(D, band_rows, T, band_sigma_px=np.array(S))
    assert est.ok, est.reason
    assert est.line_time_s == pytest.approx(L, rel=0.15), est
    # constant speed: not observable, and it says so
    const = np.tile(D.mean(axis=1, keepdims=True).mean(), D.shape)
    flat = estimate_line_time(const, band_rows, T)
    assert not flat.ok and "not observable" in flat.reason
