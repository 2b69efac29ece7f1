"""Per-object measurements from a height map on the aligned belt grid."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np

from motionstereo.errors import InputError


@dataclass(frozen=True)
class ObjectMeasurement:
    """Size of one object seen in one pair.

    Attributes:
        track_id: instance id (stable across pairs when tracked).
        length_mm, width_mm: sides of the minimum-area rectangle of the footprint.
        max_height_mm, mean_height_mm: over the object's valid pixels.
        volume_mm3: integral of height over the footprint.
        footprint_area_mm2: area of the footprint.
        centroid_x_mm, centroid_y_mm: footprint centroid, belt frame.
        valid_fraction: fraction of the footprint with a measured height.
    """

    track_id: int
    length_mm: float
    width_mm: float
    max_height_mm: float
    mean_height_mm: float
    volume_mm3: float
    footprint_area_mm2: float
    centroid_x_mm: float
    centroid_y_mm: float
    valid_fraction: float

    def to_dict(self) -> dict:
        """Plain dictionary (for CSV / JSON)."""
        return asdict(self)


def measure_objects(
    height_mm: np.ndarray,
    labels: np.ndarray,
    xyz_belt_mm: np.ndarray,
    *,
    px_per_mm: float,
    min_height_mm: float = 3.0,
    min_area_px: int = 50,
) -> list[ObjectMeasurement]:
    """Measure every labelled object.

    Args:
        height_mm: ``(H, W)`` height above the belt, NaN invalid.
        labels: ``(H, W)`` int instance labels, 0 = belt.
        xyz_belt_mm: ``(H, W, 3)`` belt-frame coordinates (for centroids).
        px_per_mm: aligned scale: each pixel covers ``1 / px_per_mm**2`` mm² of belt.
        min_height_mm: pixels lower than this are not part of the object's footprint.
        min_area_px: smaller objects are ignored.

    Returns:
        One :class:`ObjectMeasurement` per object.
    """
    if height_mm.shape != labels.shape:
        raise InputError(f"height {height_mm.shape} and labels {labels.shape} differ")
    pixel_area = 1.0 / px_per_mm**2
    out = []
    for track_id in np.unique(labels):
        if track_id == 0:
            continue
        region = labels == track_id
        h = height_mm[region]
        valid = np.isfinite(h)
        foot = region & (np.nan_to_num(height_mm, nan=0.0) >= min_height_mm)
        if foot.sum() < min_area_px:
            continue
        pts = np.column_stack(np.nonzero(foot)[::-1]).astype(np.float32)
        (_, _), (a, b), _ = cv2.minAreaRect(pts)
        hv = height_mm[foot]
        xyz = xyz_belt_mm[foot]
        out.append(ObjectMeasurement(
            track_id=int(track_id),
            length_mm=float(max(a, b) / px_per_mm),
            width_mm=float(min(a, b) / px_per_mm),
            max_height_mm=float(np.nanmax(hv)),
            mean_height_mm=float(np.nanmean(hv)),
            volume_mm3=float(np.nansum(np.clip(height_mm[region], 0, None)) * pixel_area),
            footprint_area_mm2=float(foot.sum() * pixel_area),
            centroid_x_mm=float(np.nanmean(xyz[:, 0])),
            centroid_y_mm=float(np.nanmean(xyz[:, 1])),
            valid_fraction=float(valid.mean()) if valid.size else 0.0,
        ))
    return out
