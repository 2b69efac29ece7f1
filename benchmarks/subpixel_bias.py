"""Pixel locking: the matcher's sub-pixel error on a textured plane shifted by a known amount.

A belt-like noise texture (blobs of about 1.3 px, as the `lab-sd` belt at 0.667 px/mm) is
rendered at 4x, shifted by a fraction of a pixel and brought down to 1x, so the right image
is the left one moved by exactly ``d`` px; the matcher's mean disparity over the image
(its border left out) against ``d`` is the sub-pixel bias. A cost-curve fit (``equiangular``,
``parabola``) to the SGM costs pulls values towards whole pixels (errors of opposite signs at
d = .25 and .75: ``motion``, the pipeline's, and
``default``); the same fit to the census cost summed over a box at SGM's winner
(``motion-unlocked``: ``subpixel_source="cost"``) and Gauss-Newton refinement on the intensities
(``motion-precise``) do not.

Run: ``.venv/bin/python benchmarks/subpixel_bias.py [--presets motion-unlocked,motion]``.
Printed per preset: the error at each shift, the largest |error| and the matcher's time per
pair against OpenCV's StereoSGBM (3-way, same range) on the same images, in this process.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from motionstereo.stereo import match

SHIFTS_PX = (0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1.72, 2.07)


def shifted_pair(d_px: float, *, size: tuple[int, int] = (200, 300), contrast: float = 0.16,
                 seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(left, right)`` uint8 ``(H, W)``: right = left moved by ``d_px`` (left x matches
    right x - d)."""
    h, w = size
    rng = np.random.default_rng(seed)
    pad = 64
    hi = cv2.GaussianBlur(rng.normal(0, 1, (h * 4, w * 4 + 2 * pad)), (0, 0), 2.4)
    hi = np.clip(127 + 127 * contrast * hi / hi.std(), 0, 255).astype(np.float32)

    def view(shift_hi: float) -> np.ndarray:
        moved = cv2.warpAffine(hi, np.float32([[1, 0, shift_hi], [0, 1, 0]]),
                               (hi.shape[1], hi.shape[0]), flags=cv2.INTER_CUBIC)
        low = cv2.resize(moved[:, pad:pad + 4 * w], (w, h), interpolation=cv2.INTER_AREA)
        return np.clip(np.rint(low), 0, 255).astype(np.uint8)

    return view(0.0), view(-4.0 * d_px)


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--presets", default="motion-unlocked,motion,motion-precise,default")
    args = parser.parse_args()
    pairs = {d: shifted_pair(d) for d in SHIFTS_PX}
    sgbm = cv2.StereoSGBM_create(minDisparity=-3, numDisparities=16, blockSize=5,
                                 mode=cv2.StereoSGBM_MODE_SGBM_3WAY)
    sgbm.compute(*pairs[0.0])
    t0 = time.perf_counter()
    for left, right in pairs.values():
        sgbm.compute(left, right)
    sgbm_s = (time.perf_counter() - t0) / len(pairs)
    print("shift px: " + " ".join(f"{d:6.3f}" for d in SHIFTS_PX))
    for preset in args.presets.split(","):
        errors = []
        match(*pairs[0.0], min_disparity=-3, num_disparities=10, preset=preset)  # compile
        t0 = time.perf_counter()
        for d, (left, right) in pairs.items():
            disp = match(left, right, min_disparity=-3, num_disparities=10,
                         preset=preset).disparity_px[20:-20, 30:-30]
            errors.append(float(np.nanmean(disp)) - d)
        seconds = (time.perf_counter() - t0) / len(pairs)
        print(f"{preset:15s} " + " ".join(f"{e:+6.3f}" for e in errors)
              + f"   max |error| {max(map(abs, errors)):.3f} px, time / SGBM "
              f"{seconds / sgbm_s:.2f}")


if __name__ == "__main__":
    main()
