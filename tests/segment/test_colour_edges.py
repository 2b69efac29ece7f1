"""Outlines moved in to their colour edges (:mod:`motionstereo.segment.colour_edges`), on
constructed images whose true outlines are known: a textured top on a plain belt, its edge
blurred as the aligned grid blurs an SD frame's, outlined 2 px out (the threshold
segmenter's first rise)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.segment.colour_edges import cores_at_colour_edges, edge_blur_px

SHAPE = (120, 200)
TRUE_BOX = (slice(30, 90), slice(50, 150))  # rows, columns of the object


def _scene(object_bgr: tuple[float, float, float], belt_bgr: tuple[float, float, float],
           texture_levels: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A textured object (``texture_levels`` of spread) on a plain belt (1 level of noise),
    the edge blurred by a Gaussian of 1.2 px; and the object's true mask."""
    rng = np.random.default_rng(seed)
    truth = np.zeros(SHAPE, bool)
    truth[TRUE_BOX] = True
    image = np.empty(SHAPE + (3,), np.float32)
    image[:] = belt_bgr
    texture = cv2.GaussianBlur(rng.normal(size=SHAPE).astype(np.float32), (0, 0), 1.0)
    texture *= texture_levels / texture.std()
    for c in range(3):
        image[..., c][truth] = object_bgr[c] + texture[truth]
    image = cv2.GaussianBlur(image, (0, 0), 1.2) + rng.normal(0.0, 1.0, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8), truth


def _grown(mask: np.ndarray, px: int) -> np.ndarray:
    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * px + 1,) * 2, np.uint8)).astype(bool)


def test_an_outline_2_px_out_on_a_plain_belt_moves_to_the_edge() -> None:
    # oblique-sd's box: beige, textured (22 levels), on a plain blue belt
    image, truth = _scene((90.0, 120.0, 150.0), (150.0, 70.0, 35.0), texture_levels=22.0)
    labels = np.where(_grown(truth, 2), 3, 0).astype(np.int32)
    out = cores_at_colour_edges(labels, image)
    assert out.dtype == labels.dtype and set(np.unique(out)) <= {0, 3}
    assert not (out & ~labels).any()  # never grows
    kept = out > 0
    # before: 2 px of belt all round (656 px); after: within a pixel of the true edge
    assert int((labels > 0).sum() - truth.sum()) == 656
    assert np.sum(kept & ~truth) < 0.1 * np.sum(~truth & (labels > 0))
    assert not (kept & ~_grown(truth, 1)).any()
    assert np.sum(truth & ~kept) <= 0.02 * truth.sum()  # the object itself stays
    rows, cols = np.nonzero(kept)
    assert abs((cols.max() - cols.min() + 1) - 100) <= 1  # length 100 px (was 104)
    assert abs((rows.max() - rows.min() + 1) - 60) <= 1  # width 60 px (was 64)


def test_given_heights_only_pixels_at_the_top_level_are_tested() -> None:
    """The belt 2 px past the top's ends reads the top's level (the match's fattening); along
    its sides it reads 40 mm, below the top's level (as a body's rim would): there the outline
    stays, whatever its colour."""
    image, truth = _scene((90.0, 120.0, 150.0), (150.0, 70.0, 35.0), texture_levels=22.0)
    labels = _grown(truth, 2).astype(np.int32)
    rng = np.random.default_rng(1)
    height = np.full(SHAPE, np.nan)
    height[labels > 0] = 40.0
    height[truth] = 150.0 + rng.normal(0.0, 2.0, int(truth.sum()))
    height[25:95, 45:50] = 150.0  # past the ends, the rows of the top and 2 px beyond
    height[25:95, 150:155] = 150.0
    out = cores_at_colour_edges(labels, image, height)
    kept = out > 0
    sides = (labels > 0) & ~truth & (height == 40.0)
    assert kept[sides].all()
    rows, cols = np.nonzero(kept)
    assert abs((cols.max() - cols.min() + 1) - 100) <= 1  # the ends at the edge: 100 px
    assert rows.max() - rows.min() + 1 == 64  # the sides kept: 64 px
    with pytest.raises(InputError, match="height_mm"):
        cores_at_colour_edges(labels, image, height[:-1])


def test_a_grey_object_on_a_grey_belt_keeps_its_outline() -> None:
    """The two sides' means lie closer than 20 levels: no clear edge to move to."""
    image, truth = _scene((128.0, 128.0, 128.0), (118.0, 118.0, 118.0), texture_levels=3.0)
    labels = _grown(truth, 2).astype(np.int32)
    assert np.array_equal(cores_at_colour_edges(labels, image), labels)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_strong_texture_near_the_belts_colour_loses_no_pixel_of_its_own(seed: int) -> None:
    """A textured object (40 or 60 levels of spread before the edge's blur) only 20-30 levels
    from a grey belt: where the edge counts as clear, what is taken is belt; none of the
    object's own pixels go, dark specks at its edge included."""
    for texture_levels, apart in ((40.0, 20.0), (40.0, 30.0), (60.0, 20.0)):
        image, truth = _scene((100.0 + apart,) * 3, (100.0,) * 3, texture_levels, seed)
        labels = _grown(truth, 2).astype(np.int32)
        out = cores_at_colour_edges(labels, image)
        assert not (truth & (out == 0)).any()
        assert (labels > 0).sum() - (out > 0).sum() <= 656


def test_two_objects_and_a_thin_part_and_the_border() -> None:
    """Each label moves in on its own; a 3 px strand has no inside to compare with and stays;
    an object cut by the image's border keeps its cut."""
    image, truth = _scene((90.0, 120.0, 150.0), (150.0, 70.0, 35.0), texture_levels=10.0)
    image[:, 190:] = image[60, 100]  # the object's colour reaches the right border
    labels = np.zeros(SHAPE, np.int32)
    labels[_grown(truth, 2)] = 1
    labels[100:103, 10:40] = 2  # a thin strand of belt labelled: no inner pixels near it
    labels[10:60, 185:] = 4  # cut by the border, its colour the object's
    out = cores_at_colour_edges(labels, image)
    assert np.array_equal(out == 2, labels == 2)
    assert (out[10:60, 190:] == 4).all()
    assert abs(int((out == 1).sum()) - int(truth.sum())) < 0.03 * truth.sum()


def test_bad_input_is_refused() -> None:
    image, truth = _scene((90.0, 120.0, 150.0), (150.0, 70.0, 35.0), texture_levels=10.0)
    with pytest.raises(InputError, match="does not match"):
        cores_at_colour_edges(truth.astype(np.int32), image[:, :-1])
    with pytest.raises(InputError, match="integer"):
        cores_at_colour_edges(truth.astype(np.float32), image)
    empty = np.zeros(SHAPE, np.int32)
    assert not cores_at_colour_edges(empty, image).any()
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)  # a single channel works as well
    assert cores_at_colour_edges(_grown(truth, 2).astype(np.int32), grey).sum() < \
        _grown(truth, 2).sum()


def _blurred_disc(sigma_px: float, *, radius_px: float = 40.0, contrast: float = 80.0,
                  shape: tuple[int, int] = (160, 200)) -> tuple[np.ndarray, np.ndarray]:
    """A disc ``contrast`` levels above a plain belt, rendered 4x supersampled (its edge
    anti-aliased), blurred by a Gaussian of ``sigma_px``; with its true footprint as labels."""
    h, w = shape
    ss = 4
    yy, xx = np.mgrid[0:h * ss, 0:w * ss]
    inside = np.hypot((yy + 0.5) / ss - h / 2, (xx + 0.5) / ss - w / 2) < radius_px
    fine = 60.0 + contrast * inside
    image = fine.reshape(h, ss, w, ss).mean(axis=(1, 3))
    if sigma_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), sigma_px)
    yy, xx = np.mgrid[0:h, 0:w]
    labels = (np.hypot(yy + 0.5 - h / 2, xx + 0.5 - w / 2) < radius_px).astype(np.int32)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8), labels


@pytest.mark.parametrize("sigma_px", [0.0, 1.5, 2.5])
def test_the_edge_blur_is_the_gaussian_that_spread_the_edge(sigma_px: float) -> None:
    image, labels = _blurred_disc(sigma_px)
    blur, used = edge_blur_px(labels, cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    assert used > 200
    if sigma_px == 0:
        # a sharp (anti-aliased) edge: the central difference's own reach, 0.6-0.8 px
        assert 0.6 < blur < 0.8
    else:
        # the blur and that reach in quadrature
        assert blur == pytest.approx(float(np.hypot(sigma_px, 0.6)), rel=0.08)
    # an outline a pixel or two off the edge (a segmenter's first rise) reads the same
    grown = cv2.dilate(labels.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(np.int32)
    assert edge_blur_px(grown, image)[0] == pytest.approx(blur, rel=0.08)


def test_no_clear_edge_reads_no_blur() -> None:
    rng = np.random.default_rng(2)
    textured = np.clip(100 + rng.normal(0, 30, (160, 200)), 0, 255).astype(np.uint8)
    _, labels = _blurred_disc(1.0)
    assert edge_blur_px(labels, textured)[0] is None
    assert edge_blur_px(np.zeros_like(labels), textured) == (None, 0)
    with pytest.raises(InputError, match="does not match"):
        edge_blur_px(labels[1:], textured)
