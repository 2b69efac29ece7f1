"""The masked NCC's shortcuts give numpy's and SciPy's numbers, bit for bit (issue 18).

The mask's row spectra transform one wholly valid row for all such rows
(``_mask_spectra``): checked against SciPy's transform of the whole mask.

``phase.masked_ncc_u`` sums ``conj(a) * b`` over the rows of two frames' spectra six times;
``_row_sums_of_products`` does the six in one pass, with numpy's complex product (fused
multiply-adds where numpy's loops use them, which ``_numpy_complex_product`` probes). Checked
against ``(np.conj(a) * b).sum(axis=0)`` and the NCC written out with numpy, on masked
frames of a textured belt with objects cut out, for both kinds of product.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft

from motionstereo.motion import phase
from motionstereo.motion.phase import masked_ncc_u, ncc_terms


def _frames(rng: np.random.Generator, shape: tuple[int, int], travel_px: int
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    h, w = shape
    belt = rng.normal(100.0, 12.0, (h, w + travel_px)).astype(np.float32)
    prev, curr = belt[:, travel_px:], belt[:, :w]
    valid_prev = rng.random((h, w)) > 0.05
    valid_curr = np.ones((h, w), bool)
    valid_curr[h // 3: h // 2, w // 4: w // 3] = False  # an object
    return prev.copy(), curr.copy(), valid_prev, valid_curr


def _ncc_by_numpy(tp: phase.NccTerms, tc: phase.NccTerms) -> np.ndarray:
    """``masked_ncc_u``'s NCC with numpy's products (the computation before the kernel)."""
    w, n_fft = tp.width, tp.n_fft

    def xcorr(fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
        c = scipy.fft.irfft((np.conj(fa) * fb).sum(axis=0), n=n_fft)
        return np.concatenate([c[n_fft - (w - 1):], c[:w]])

    n = xcorr(tp.mask, tc.mask)
    sf = xcorr(tp.image, tc.mask)
    sg = xcorr(tp.mask, tc.image)
    sff = xcorr(tp.image_sq, tc.mask)
    sgg = xcorr(tp.mask, tc.image_sq)
    sfg = xcorr(tp.image, tc.image)
    need = 0.05 * min(tp.count, tc.count)
    with np.errstate(invalid="ignore", divide="ignore"):
        num = sfg - sf * sg / n
        den = (sff - sf * sf / n) * (sgg - sg * sg / n)
        ncc = num / np.sqrt(np.maximum(den, 0))
    ncc[~(n > max(need, 16.0)) | ~(den > 0)] = np.nan
    return ncc


@pytest.mark.parametrize("full_rows", ["none", "one", "some", "all"])
def test_mask_spectra_are_scipys(full_rows: str) -> None:
    rng = np.random.default_rng(len(full_rows))
    h, w = 23, 150
    valid = np.ones((h, w), bool)
    cut = {"none": h, "one": h - 1, "some": 9, "all": 0}[full_rows]
    valid[:cut] = rng.random((cut, w)) > 0.3
    n_fft = 2 * w + 6
    got = phase._mask_spectra(valid, n_fft)
    np.testing.assert_array_equal(
        got, scipy.fft.rfft(valid.astype(np.float64), n=n_fft, axis=1))
    assert got.dtype == np.complex128 and got.flags.c_contiguous


def test_numpy_product_is_one_the_kernel_makes() -> None:
    # numpy multiplies with or without fused multiply-adds; on an unknown product the
    # numpy path is taken (exact too), so this machine's must be known for the speed-up
    assert phase._numpy_complex_product() in ("fused", "plain")


@pytest.mark.parametrize("shape", [(40, 97), (61, 128)])
def test_ncc_is_numpys(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(shape[1])
    prev, curr, valid_prev, valid_curr = _frames(rng, shape, 9)
    tp, tc = ncc_terms(prev, valid_prev), ncc_terms(curr, valid_curr)
    shifts, ncc = masked_ncc_u(tp, tc)
    want = _ncc_by_numpy(tp, tc)
    np.testing.assert_array_equal(ncc, want)
    assert shifts[int(np.nanargmax(ncc))] == 9  # the travel
    kind = phase._numpy_complex_product()
    other = phase._row_sums_of_products(tp.mask, tp.image, tp.image_sq, tc.mask, tc.image,
                                        tc.image_sq, kind != "fused")
    mine = phase._spectra_products(tp, tc)
    # the other kind of product rounds differently: the probe decides
    assert any(not np.array_equal(a, b) for a, b in zip(mine, other, strict=True))


@pytest.mark.parametrize("fused", [True, False])
def test_row_sums_are_numpys_with_that_product(fused: bool) -> None:
    rng = np.random.default_rng(5)
    a, b = (rng.normal(size=(17, 65)) + 1j * rng.normal(size=(17, 65)) for _ in range(2))
    got = phase._row_sums_of_products(a, b, a * 2, b, a, b * 3, fused)
    pairs = ((a, b), (b, b), (a, a), (a * 2, b), (a, b * 3), (b, a))
    for row, (x, y) in zip(got, pairs, strict=True):
        if fused == (phase._numpy_complex_product() == "fused"):
            np.testing.assert_array_equal(row, (np.conj(x) * y).sum(axis=0))
        else:
            np.testing.assert_allclose(row, (np.conj(x) * y).sum(axis=0), rtol=1e-12)
