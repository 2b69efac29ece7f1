"""Pixels matched beyond the earlier frame's edge: a speck matched far above everything
measured around it, whose counterpart at its neighbours' height the earlier frame shows, is
a mismatch; an object's part beyond the edge stays cut."""

from __future__ import annotations

import numpy as np

from motionstereo.pipeline.monocular import _unsupported_beyond_view


def _residual_with_a_face() -> np.ndarray:
    """Residual disparities (px) of a tall face (14 px) beside a low one (2 px)."""
    residual = np.full((40, 60), 2.0, np.float32)
    residual[:, 30:] = 14.0
    return residual


def test_a_speck_matched_above_its_neighbours_is_a_mismatch() -> None:
    residual = _residual_with_a_face()
    unseen = np.zeros(residual.shape, bool)
    residual[20, 29:31] = 27.0  # its match would lie beyond the edge
    unseen[20, 29:31] = True
    has_data = np.ones(residual.shape, bool)
    np.testing.assert_array_equal(_unsupported_beyond_view(residual, unseen, has_data),
                                  unseen)
    # ... unless the earlier frame does not show it at its neighbours' height either
    has_data[:, :20] = False
    assert not _unsupported_beyond_view(residual, unseen, has_data).any()


def test_an_objects_part_beyond_the_edge_stays_unseen() -> None:
    residual = _residual_with_a_face()
    # the face's pixels by the edge, at its own height: a speck, but supported
    speck = np.zeros(residual.shape, bool)
    speck[10, 5:7] = True
    residual[10, 5:7] = 2.5
    # a broad part beyond the edge, matched higher than the belt beside it
    part = np.zeros(residual.shape, bool)
    part[25:35, 0:8] = True
    residual[part] = 20.0
    unseen = speck | part
    assert not _unsupported_beyond_view(residual, unseen, np.ones(residual.shape, bool)).any()


def test_nothing_unseen_is_nothing_mismatched() -> None:
    residual = _residual_with_a_face()
    nothing = np.zeros(residual.shape, bool)
    assert not _unsupported_beyond_view(residual, nothing, ~nothing).any()
