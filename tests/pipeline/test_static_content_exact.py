"""The static-content test's shortcuts (one numba pass for its first test, Wu's labelling
for the specks) give exactly numpy's and ``connectedComponentsWithStats``'s results."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.pipeline import static_content


def _numpy_first_test(a: np.ndarray, b: np.ndarray, tested: np.ndarray, min_texture_dn: float,
                      min_zncc: float) -> tuple[np.ndarray, np.ndarray]:
    k = (5, 5)
    mean_a, mean_b = cv2.blur(a, k), cv2.blur(b, k)
    var_a = np.maximum(cv2.blur(a * a, k) - mean_a * mean_a, 0.0)
    var_b = np.maximum(cv2.blur(b * b, k) - mean_b * mean_b, 0.0)
    floor = np.float32(min_texture_dn) ** 2
    found = (var_a >= floor) & (var_b >= floor)
    found &= cv2.blur(a * b, k) - mean_a * mean_b >= min_zncc * np.sqrt(var_a * var_b)
    return found & tested, var_a


@pytest.mark.parametrize(("noise_dn", "min_texture_dn", "min_zncc"),
                         [(3, 5.0, 0.9), (12, 2.0, 0.5), (1, 8.0, 0.99)])
def test_the_first_test_is_numpys(noise_dn: int, min_texture_dn: float, min_zncc: float
                                  ) -> None:
    rng = np.random.default_rng(noise_dn)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (120, 200)), (0, 0), 1.5)
    a = np.clip(texture, 0, 255).astype(np.uint8).astype(np.float32)
    b = np.clip(texture + rng.normal(0, noise_dn, texture.shape), 0, 255).astype(np.uint8)
    b = b.astype(np.float32)
    tested = np.ones(a.shape, bool)
    tested[:, :15] = False
    expected, var_a = _numpy_first_test(a, b, tested, min_texture_dn, min_zncc)
    assert 0.05 < expected.mean() < 0.95  # some pixels on either side of the thresholds
    k = (5, 5)
    found, var = static_content._textured_alike(
        cv2.blur(a, k), cv2.blur(a * a, k), cv2.blur(b, k), cv2.blur(b * b, k),
        cv2.blur(a * b, k), tested, np.float32(min_texture_dn) ** 2, np.float32(min_zncc))
    np.testing.assert_array_equal(found, expected)
    np.testing.assert_array_equal(var.view(np.uint32), var_a.view(np.uint32))


@pytest.mark.parametrize("density", [0.02, 0.3, 0.6])
def test_without_specks_keeps_the_regions_connected_components_keep(density: float) -> None:
    rng = np.random.default_rng(int(density * 100))
    mask = rng.random((150, 230)) < density
    for min_region_px in (1, 3, 48):
        _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8),
                                                               connectivity=8)
        keep = stats[:, cv2.CC_STAT_AREA] >= min_region_px
        keep[0] = False
        np.testing.assert_array_equal(static_content._without_specks(mask, min_region_px),
                                      keep[labels])


@pytest.mark.parametrize("split_rows", [1, 3, 16])
def test_without_small_regions_in_row_segments_keeps_what_the_whole_labelling_keeps(
        split_rows: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Labelled in segments of rows (split at runs of empty rows), the regions kept are
    those the whole mask's labelling keeps: bands of specks separated by 1, 2, 3, 16 and 17
    empty rows, regions at the frame's edges, one joined across rows only diagonally, one
    of exactly ``min_px`` pixels."""
    monkeypatch.setattr(static_content, "_SPLIT_ROWS", split_rows)
    rng = np.random.default_rng(split_rows)
    mask = np.zeros((160, 230), bool)
    y = 0
    for gap in (1, 2, 3, 16, 17, 1):
        mask[y:y + 6] = rng.random((6, 230)) < 0.35
        y += 6 + gap
    mask[-3:, -40:] = rng.random((3, 40)) < 0.5  # at the bottom and right edges
    mask[y + 2:y + 8, 50:58] = np.eye(6, 8, dtype=bool)  # a diagonal line, 6 px
    mask[y + 2:y + 4, 100:103] = True  # exactly 6 px
    for min_px in (1, 6, 7, 30):
        _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8),
                                                               connectivity=8)
        keep = stats[:, cv2.CC_STAT_AREA] >= min_px
        keep[0] = False
        got = static_content.without_small_regions(mask, min_px)
        assert got.dtype == bool and np.array_equal(got, keep[labels])
    assert static_content.without_small_regions(mask, 6)[y + 2, 50]  # the diagonal kept
    assert not static_content.without_small_regions(mask, 7)[y + 2, 100]
    empty = np.zeros((5, 7), bool)
    assert not static_content.without_small_regions(empty, 1).any()
    with pytest.raises(InputError):
        static_content.without_small_regions(np.zeros((2, 3, 4), bool), 1)
