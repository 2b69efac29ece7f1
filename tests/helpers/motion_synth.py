"""Hand-made synthetic inputs for the belt-motion tests (independent of motionstereo.synth).

A belt texture is band-limited periodic noise, so shifting it by any sub-pixel amount with a
Fourier phase ramp is exact; foreground "objects" are blobs with their own texture that move by
a different amount (closer to the camera), and their mask is returned.
"""

from __future__ import annotations

import cv2
import numpy as np


def periodic_texture(
    shape: tuple[int, int], *, seed: int = 0, blur_px: float = 1.5, contrast: float = 40.0
) -> np.ndarray:
    """Spectrum of a periodic, band-limited grey texture (complex, for exact shifting)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    noise = rng.standard_normal((h, w))
    spec = np.fft.fft2(noise)
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    env = np.exp(-2 * (np.pi * blur_px) ** 2 * (fx**2 + fy**2))
    spec *= env
    spec[0, 0] = 0
    img = np.real(np.fft.ifft2(spec))
    spec *= contrast / img.std()
    return spec


def render_shift(spec: np.ndarray, du_px: float, dv_px: float = 0.0) -> np.ndarray:
    """Image of the texture translated by (du, dv) px (content moves towards +u for du > 0)."""
    h, w = spec.shape
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    ramp = np.exp(-2j * np.pi * (fx * du_px + fy * dv_px))
    return np.real(np.fft.ifft2(spec * ramp)) + 128.0


def quantize(img: np.ndarray, *, noise: float = 0.0, rng: np.random.Generator | None = None):
    """uint8 image with optional Gaussian sensor noise."""
    if noise > 0:
        rng = rng or np.random.default_rng(1)
        img = img + rng.normal(0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def blobs_mask(shape: tuple[int, int], coverage: float, *, seed: int = 0) -> np.ndarray:
    """Random ellipses covering about ``coverage`` of the image (bool)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    mask = np.zeros((h, w), np.uint8)
    while mask.mean() < coverage:
        c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        ax = (int(rng.uniform(0.05, 0.2) * w), int(rng.uniform(0.05, 0.2) * h))
        cv2.ellipse(mask, c, ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    return mask.astype(bool)


def pair_with_objects(
    shape: tuple[int, int],
    du_px: float,
    *,
    coverage: float = 0.4,
    object_gain: float = 1.25,
    seed: int = 0,
    noise: float = 1.0,
    pad: int = 64,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Two frames of a belt moving ``du_px`` with objects moving ``object_gain * du_px``.

    Returns:
        ``(frame0, frame1, fg0, fg1)``: uint8 frames ``shape`` and bool foreground masks.
    """
    h, w = shape
    big = (h + 2 * pad, w + 2 * pad)
    belt = periodic_texture(big, seed=seed)
    obj = periodic_texture(big, seed=seed + 1000, blur_px=2.5, contrast=60)
    m0 = blobs_mask(shape, coverage, seed=seed + 7) if coverage > 0 else np.zeros(shape, bool)
    du_obj = object_gain * du_px
    # object mask in frame 1: the frame-0 mask moved by the object's displacement
    shift = np.float32([[1, 0, du_obj], [0, 1, 0]])
    m1 = cv2.warpAffine(m0.astype(np.uint8), shift, (w, h), flags=cv2.INTER_NEAREST) != 0
    rng = np.random.default_rng(seed + 99)
    frames = []
    for du, mask in ((0.0, m0), (du_px, m1)):
        b = render_shift(belt, du)[pad:-pad, pad:-pad]
        o = render_shift(obj, du * object_gain)[pad:-pad, pad:-pad] + 40
        frames.append(quantize(np.where(mask, o, b), noise=noise, rng=rng))
    return frames[0], frames[1], m0, m1
