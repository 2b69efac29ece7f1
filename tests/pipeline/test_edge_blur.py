"""The run's edge blur (:mod:`motionstereo.pipeline.edge_blur`): the median of its pairs'
reads and the warning from its bound. The reads themselves are tested on constructed blurred
edges (tests/segment/test_colour_edges.py) and on a defocused render
(tests/pipeline/test_belt_surface.py)."""

from __future__ import annotations

from motionstereo.pipeline.edge_blur import (
    EDGE_BLUR_WARN_PX,
    edge_blur_summary,
    edge_blur_warning,
)


def test_the_runs_edge_blur_is_the_median_of_its_pairs_and_warns_from_its_bound() -> None:
    records = [{"pair": 0, "edge_blur_px": 1.4, "edge_blur_pixels": 300},
               {"pair": 1, "edge_blur_px": 1.6, "edge_blur_pixels": 250},
               {"pair": 2, "edge_blur_px": 0.9, "edge_blur_pixels": 40},
               {"pair": 3, "edge_blur_pixels": 3}]  # too few clear edge pixels: not read
    s = edge_blur_summary(records)
    assert s["pairs"] == 3 and s["median_px"] == 1.4 and s["max_px"] == 1.6
    assert s["edge_pixels"] == 590 and s["warn_from_px"] == EDGE_BLUR_WARN_PX
    warning = edge_blur_warning(s)
    assert warning.startswith("the frames are soft") and "1.40 px" in warning
    assert "median of 3 pair(s)" in warning
    sharp = edge_blur_summary([{"pair": 0, "edge_blur_px": 0.7, "edge_blur_pixels": 500}])
    assert edge_blur_warning(sharp) is None
    none = edge_blur_summary(records[3:])
    assert none["pairs"] == 0 and "no pair showed a clear edge" in none["reason"]
    assert edge_blur_warning(none) is None
