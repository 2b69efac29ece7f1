"""``moves_like_belt`` with the objects' pixels explained: a dark box on a plain belt, its top
displaced by its height between the frames, leaves the belt beside it moving like the belt,
and what moved on its own away from it is still found."""

from __future__ import annotations

import numpy as np

from motionstereo.pipeline.foreground import dilated, moves_like_belt


def _box_on_a_plain_belt(rng: np.random.Generator, displaced_px: int
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A plain light belt (180 DN, sensor noise 1 DN) already shifted by the travel, a dark
    box (40 DN) whose top sits ``displaced_px`` further back in the earlier frame, and a
    patch 30 px ahead of the box that moved on its own (a texture of the belt's mean).

    Returns:
        ``(left, right_shifted, region, box in either frame)``.
    """
    h, w = 120, 220
    left = 180.0 + rng.normal(0.0, 1.0, (h, w))
    right = 180.0 + rng.normal(0.0, 1.0, (h, w))
    y0, y1, x0, x1 = 40, 80, 80, 130
    left[y0:y1, x0:x1] = 40.0
    right[y0:y1, x0 - displaced_px:x1 - displaced_px] = 40.0
    left[50:70, 160:180] = rng.uniform(120.0, 240.0, (20, 20))
    box = np.zeros((h, w), bool)
    box[y0:y1, x0 - displaced_px:x1] = True
    region = np.zeros((h, w), bool)
    region[4:h - 4, 4:w - 4] = True
    as_bgr = [np.repeat(np.clip(f, 0, 255)[..., None], 3, axis=2).astype(np.uint8)
              for f in (left, right)]
    return as_bgr[0], as_bgr[1], region, box


def test_the_belt_beside_a_displaced_dark_box_moves_like_the_belt() -> None:
    rng = np.random.default_rng(11)
    left, right, region, box = _box_on_a_plain_belt(rng, displaced_px=3)
    explained = dilated(box, np.ones((5, 5), np.uint8))
    beside = dilated(box, np.ones((31, 31), np.uint8)) & ~explained
    beside[:, 150:] = False  # not the patch that moved on its own
    # the band-pass spreads the box's displaced edge over the belt beside it
    plain = ~moves_like_belt(left, right, 0.0, region)
    assert (plain & beside).sum() > 100
    moves = moves_like_belt(left, right, 0.0, region, explained=explained)
    assert not (~moves & beside).any()
    patch = np.zeros_like(region)
    patch[52:68, 162:178] = True
    assert (~moves)[patch].all()


def test_all_explained_is_all_belt() -> None:
    rng = np.random.default_rng(12)
    left, right, region, _ = _box_on_a_plain_belt(rng, displaced_px=3)
    np.testing.assert_array_equal(
        moves_like_belt(left, right, 0.0, region, explained=np.ones_like(region)), True)
