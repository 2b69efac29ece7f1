"""The geometric check's broad low regions: whole parts that survive an erosion."""

from __future__ import annotations

import numpy as np

from motionstereo.pipeline.monocular import _broad_parts


def test_broad_parts_are_kept_whole_and_thin_slivers_dropped() -> None:
    mask = np.zeros((60, 90), bool)
    mask[10:30, 10:30] = True  # broad: a 20 px square ...
    mask[19:21, 30:70] = True  # ... with a 2 px tail, kept with it (one part)
    mask[45:47, 5:80] = True  # a 2 px sliver alone: dropped
    mask[40:55, 82:88] = True  # 6 px wide: gone at radius 3 (7 px disk), kept at 2
    kept = _broad_parts(mask, 3)
    expected = np.zeros_like(mask)
    expected[10:30, 10:30] = True
    expected[19:21, 30:70] = True
    assert np.array_equal(kept, expected)
    assert kept[40:55, 82:88].sum() == 0 and _broad_parts(mask, 2)[40:55, 82:88].all()
    empty = np.zeros((5, 5), bool)
    assert not _broad_parts(empty, 3).any()
