"""Are the frames sharp? The run's objects' edges, and the warning when they are spread.

A soft image (a lens out of focus, spray on the housing, motion blur) spreads every edge. On
a plain, painted belt nothing else shows it, yet it costs the measurements: `sea` through a
lens defocused by 1.5 px read its fish's heights 3.7 mm lower (median error -0.3 -> -4.0
mm) and their widths 1-9 mm wider, with no warning (docs/results.md, 2026-12-21, session 20).
Each pair's writer reads the blur of its objects' clear edges
(:func:`~motionstereo.segment.colour_edges.edge_blur_px`: ``edge_blur_px`` in the pair's
record and ``pairs.csv``); the run takes their median (:func:`edge_blur_summary`) and warns
(:func:`edge_blur_warning`). On a textured belt the matching precision says as much
(:func:`~motionstereo.pipeline.belt_surface.belt_noise_warning`); grey objects on a grey belt
have no clear edge to read.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: a run warns when its objects' edges read this blurred or more (the median over its pairs'
#: medians), sigma px on the aligned grid: sharp renders read 0.5-0.95 px (`lab` 0.56,
#: `lab-sd` 0.48, `sea` 0.70, `sea-fish-round` 0.71, `oblique-sd` 0.75, `markers` 0.94,
#: its printed squares; motion blur, the video's compression and the grid's resampling
#: included); `sea`
#: through a lens defocused by 1.5 px reads 1.60, `lab-sd` by 2.5 px 1.77
EDGE_BLUR_WARN_PX = 1.2


def edge_blur_summary(records: list[dict[str, Any]], *,
                      warn_px: float = EDGE_BLUR_WARN_PX) -> dict[str, Any]:
    """The run's edge blur: the median over the pairs that read one of their ``edge_blur_px``.

    Returns:
        ``{"pairs": 0, "reason": ...}`` when no pair read a clear edge; else ``pairs``,
        ``median_px``, ``max_px``, ``edge_pixels`` (summed over the pairs) and
        ``warn_from_px``.
    """
    read = [(float(r["edge_blur_px"]), int(r.get("edge_blur_pixels") or 0)) for r in records
            if isinstance(r.get("edge_blur_px"), int | float)
            and math.isfinite(r["edge_blur_px"])]
    if not read:
        return {"pairs": 0, "reason": "no pair showed a clear edge between an object and the "
                                      "belt (objects coloured like the belt, or none)"}
    blur = np.array([b for b, _ in read])
    return {"pairs": len(read), "median_px": round(float(np.median(blur)), 3),
            "max_px": round(float(blur.max()), 3), "edge_pixels": sum(n for _, n in read),
            "warn_from_px": warn_px}


def edge_blur_warning(summary: dict[str, Any]) -> str | None:
    """The run's warning when its objects' edges are spread (:func:`edge_blur_summary`'s
    median at ``warn_from_px`` or more); None when they are not or none was read."""
    if not summary.get("pairs") or summary["median_px"] < summary["warn_from_px"]:
        return None
    return (f"the frames are soft: the objects' edges are spread by a blur of "
            f"{summary['median_px']:.2f} px (sigma, the median of {summary['pairs']} pair(s)), "
            "where sharp frames read 0.5-0.95 px: a lens out of focus, spray on the housing or "
            "motion blur; outlines read wide and, on a plain belt, heights low (edge_blur_px "
            "in pairs.csv, edge_blur in summary.json)")
