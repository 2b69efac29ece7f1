"""One 3D model per tracked object, fused from every pair that saw it.

A single motion-stereo pair sees an object from one position under the camera: the top and
the faces turned towards the camera. As the belt carries the object through the view, its
leading face is seen first, then the top, then its trailing face. Moving each pair's
belt-frame points back by the belt position of the pair's left frame puts all of them in one
belt-fixed frame, where the object stands still; averaging them on a voxel grid gives a model
that is more complete than any single view and less noisy (each voxel is the mean of several
independent measurements). The object must be rigid and must not slide on the belt.

The algorithms here work on arrays; :func:`motionstereo.reconstruct.model_files` reads and
writes a run's files.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from motionstereo.errors import InputError


@dataclass(frozen=True)
class Observation:
    """The points of one object seen in one pair.

    Attributes:
        pair: the pair index.
        xyz_belt_mm: ``(N, 3)`` float belt-frame points (x along travel, z = height), mm.
        colour_rgb: ``(N, 3)`` uint8 colours.
        confidence: ``(N,)`` matcher confidence in ``[0, 1]``.
        belt_position_mm: belt position of the pair's left frame (``frames.csv``), mm.
    """

    pair: int
    xyz_belt_mm: np.ndarray
    colour_rgb: np.ndarray
    confidence: np.ndarray
    belt_position_mm: float

    def __post_init__(self) -> None:
        n = len(self.xyz_belt_mm)
        xyz = np.asarray(self.xyz_belt_mm)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise InputError(f"pair {self.pair}: xyz_belt_mm must be (N, 3), got {xyz.shape}")
        if np.shape(self.colour_rgb) != (n, 3) or np.shape(self.confidence) != (n,):
            raise InputError(
                f"pair {self.pair}: colour_rgb {np.shape(self.colour_rgb)} and confidence "
                f"{np.shape(self.confidence)} must be ({n}, 3) and ({n},)")
        if not np.isfinite(self.belt_position_mm):
            raise InputError(f"pair {self.pair}: belt position is not finite")


@dataclass(frozen=True)
class ObjectModel:
    """A fused object model in its own frame.

    The object frame is the belt-fixed frame moved so that the origin lies on the belt below
    the centre of the object's footprint; x still runs along the travel and z is the height.

    Attributes:
        track_id: the object's track id.
        xyz_mm: ``(M, 3)`` float32 voxel means, object frame, mm.
        colour_rgb: ``(M, 3)`` uint8 mean colours.
        confidence: ``(M,)`` float32 mean matcher confidence.
        n_views: ``(M,)`` int32 number of pairs that confirm each voxel (have a point within
            the support radius of one of its points).
        origin_belt_mm: ``(3,)`` the object-frame origin in the belt-fixed frame (belt frame
            of belt position 0), mm.
        pairs: the pairs fused.
        voxel_mm: the voxel size used.
    """

    track_id: int
    xyz_mm: np.ndarray
    colour_rgb: np.ndarray
    confidence: np.ndarray
    n_views: np.ndarray
    origin_belt_mm: np.ndarray
    pairs: tuple[int, ...]
    voxel_mm: float

    def __len__(self) -> int:
        return len(self.xyz_mm)


def fuse_observations(
    track_id: int,
    observations: Sequence[Observation],
    *,
    voxel_mm: float = 1.0,
    min_views: int = 3,
    support_mm: float = 4.0,
    min_height_mm: float = 2.0,
) -> ObjectModel:
    """Fuse one object's observations into a model.

    Args:
        track_id: the object's track id (recorded in the model).
        observations: the object's points in each pair that saw it.
        voxel_mm: edge of the averaging voxels, mm.
        min_views: a point is kept when at least this many pairs (its own included) have a
            point near it (within about ``support_mm``, see :func:`_view_support`; capped at
            the number of pairs): the multi-view consistency test that removes mismatches no
            other view confirms.
        support_mm: the consistency distance, mm (a few times the depth noise).
        min_height_mm: points lower than this are belt, not object.

    Returns:
        The model; it has no points when no observation has any (check ``len(model)``).
    """
    if not voxel_mm > 0:
        raise InputError(f"voxel_mm must be > 0, got {voxel_mm}")
    if min_views < 1:
        raise InputError(f"min_views must be >= 1, got {min_views}")
    if not support_mm > 0:
        raise InputError(f"support_mm must be > 0, got {support_mm}")
    pts, rgb, conf, pair_of = [], [], [], []
    for k, obs in enumerate(observations):
        xyz = np.asarray(obs.xyz_belt_mm, np.float64)
        keep = np.all(np.isfinite(xyz), axis=1) & (xyz[:, 2] >= min_height_mm)
        shifted = xyz[keep] - np.array([obs.belt_position_mm, 0.0, 0.0])
        pts.append(shifted)
        rgb.append(np.asarray(obs.colour_rgb)[keep].astype(np.float64))
        conf.append(np.clip(np.asarray(obs.confidence, np.float64)[keep], 0.0, 1.0))
        pair_of.append(np.full(len(shifted), k, np.int64))
    pairs = tuple(int(o.pair) for o in observations)
    if not pts or sum(len(p) for p in pts) == 0:
        return _empty_model(track_id, pairs, voxel_mm)
    xyz = np.concatenate(pts)
    colour = np.concatenate(rgb)
    weight = np.concatenate(conf) + 1e-3  # a zero-confidence point still counts a little
    view = np.concatenate(pair_of)
    support = _view_support(xyz, view, len(observations), support_mm)
    keep = support >= min(min_views, len(observations))
    xyz, colour, weight, view, support = (
        xyz[keep], colour[keep], weight[keep], view[keep], support[keep])
    if len(xyz) == 0:
        return _empty_model(track_id, pairs, voxel_mm)

    _, voxel, counts = np.unique(_packed_keys(xyz, voxel_mm), return_inverse=True,
                                 return_counts=True)
    voxel = voxel.ravel()
    n_voxels = len(counts)
    wsum = np.bincount(voxel, weights=weight, minlength=n_voxels)
    mean_xyz = np.stack([np.bincount(voxel, weights=weight * xyz[:, i], minlength=n_voxels)
                         for i in range(3)], axis=1) / wsum[:, None]
    mean_rgb = np.stack([np.bincount(voxel, weights=colour[:, i], minlength=n_voxels)
                         for i in range(3)], axis=1) / counts[:, None]
    mean_conf = np.bincount(voxel, weights=weight - 1e-3, minlength=n_voxels) / counts
    # a voxel mean only averages the points that fell into it: a surface lying along a voxel
    # face splits into two layers. The mean of all points within one voxel edge averages
    # across faces, so the noise normal to the surface shrinks as it should.
    mean_xyz = _ball_mean(mean_xyz, xyz, weight, voxel_mm)
    n_views = np.zeros(n_voxels, np.int64)
    np.maximum.at(n_views, voxel, support)
    origin = np.array([*mean_xyz[:, :2].mean(axis=0), 0.0])
    return ObjectModel(
        track_id=int(track_id),
        xyz_mm=(mean_xyz - origin).astype(np.float32),
        colour_rgb=np.clip(np.round(mean_rgb), 0, 255).astype(np.uint8),
        confidence=mean_conf.astype(np.float32),
        n_views=n_views.astype(np.int32),
        origin_belt_mm=origin,
        pairs=pairs,
        voxel_mm=float(voxel_mm),
    )


def _median_by_group(group: np.ndarray, n_groups: int, values: np.ndarray) -> np.ndarray:
    """``(n_groups,)`` median of ``values`` in each group (``group`` in ``[0, n_groups)``, every
    group non-empty)."""
    order = np.lexsort((values, group))
    starts = np.searchsorted(group[order], np.arange(n_groups))
    ends = np.append(starts[1:], len(order))
    v = values[order]
    return 0.5 * (v[starts + (ends - starts - 1) // 2] + v[starts + (ends - starts) // 2])


def _ball_mean(centres: np.ndarray, points: np.ndarray, weight: np.ndarray, radius_mm: float,
               *, max_neighbours: int = 24) -> np.ndarray:
    """Weighted mean of the ``points`` within ``radius_mm`` of each centre (itself if none)."""
    k = min(max_neighbours, len(points))
    dist, idx = cKDTree(points).query(centres, k=k, distance_upper_bound=radius_mm)
    dist, idx = dist.reshape(len(centres), k), idx.reshape(len(centres), k)
    ok = np.isfinite(dist)
    idx = np.where(ok, idx, 0)
    w = np.where(ok, weight[idx], 0.0)
    total = w.sum(axis=1)
    mean = np.einsum("mk,mkc->mc", w, points[idx]) / np.maximum(total, 1e-12)[:, None]
    return np.where(total[:, None] > 0, mean, centres)


def _packed_keys(xyz: np.ndarray, cell_mm: float, offset_mm: float = 0.0) -> np.ndarray:
    """One int64 per point naming its cell (21 bits a coordinate: +-1M cells)."""
    k = np.floor((xyz + offset_mm) / cell_mm).astype(np.int64) + (1 << 20)
    if k.min(initial=0) < 0 or k.max(initial=0) >= (1 << 21):
        raise InputError(f"points span more than 2M cells of {cell_mm} mm")
    return (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]


def _view_support(xyz: np.ndarray, view: np.ndarray, n_views: int, radius_mm: float
                  ) -> np.ndarray:
    """For each point, the number of views (its own included) with a point near it.

    "Near" is "in the same cube of edge ``radius_mm``" on either of two grids staggered by
    half a cube, so that a surface lying along a cube face is still confirmed: a point
    within about ``radius_mm / 2`` always shares a cube, one farther than ``radius_mm * 3**0.5``
    never does. Linear in the number of points, unlike radius searches per view pair.
    """
    support = np.zeros(len(xyz), np.int64)
    for offset in (0.0, 0.5 * radius_mm):
        cell = _packed_keys(xyz, radius_mm, offset)
        cells, inverse = np.unique(cell, return_inverse=True)
        combos = np.unique(inverse.ravel() * np.int64(n_views + 1) + view)
        views_per_cell = np.bincount(combos // (n_views + 1), minlength=len(cells))
        support = np.maximum(support, views_per_cell[inverse.ravel()])
    return support


def _empty_model(track_id: int, pairs: tuple[int, ...], voxel_mm: float) -> ObjectModel:
    return ObjectModel(int(track_id), np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8),
                       np.zeros(0, np.float32), np.zeros(0, np.int32), np.zeros(3), pairs,
                       float(voxel_mm))


@dataclass(frozen=True)
class ModelMeasurement:
    """Size of a fused model.

    Attributes:
        length_mm, width_mm: extents of the points seen from above, along the sides of
            their minimum-area rectangle (trimmed, see :func:`measure_model`).
        height_mm: the highest footprint cell, each cell at the median height of its points.
        volume_mm3: integral over the footprint of each cell's median height (cells inside
            the outline that no view saw take the height of the cells around them).
        footprint_area_mm2: area of the footprint cells, holes filled.
        n_points: voxels in the model.
    """

    length_mm: float
    width_mm: float
    height_mm: float
    volume_mm3: float
    footprint_area_mm2: float
    n_points: int


def measure_model(model: ObjectModel, *, cell_mm: float | None = None,
                  trim_percent: float = 0.1) -> ModelMeasurement | None:
    """Length, width, height, volume and footprint of a model; None when it has no points.

    Args:
        model: a fused model.
        cell_mm: footprint grid cell (default: twice the model's voxel, so that the cells of a
            surface seen from above have no gaps).
        trim_percent: the extents run between this percentile of the points and its
            complement, so that a few stray points at the rim do not set the size.
    """
    if len(model) == 0:
        return None
    cell = float(cell_mm or 2.0 * model.voxel_mm)
    xyz = model.xyz_mm.astype(np.float64)
    ij = np.floor(xyz[:, :2] / cell).astype(np.int64)
    cells, inverse = np.unique(ij, axis=0, return_inverse=True)
    # each cell's height is the median of its points: a fused surface is a shell as thick as
    # the height noise, and its top (the maximum) read 5-15 mm high and volumes 40-160 %
    # large on the sea clip; the median is also the mean height of a sloping face in the cell
    top = _median_by_group(inverse.ravel(), len(cells), xyz[:, 2])
    lo = cells.min(axis=0)
    shape = tuple(cells.max(axis=0) - lo + 3)
    gi, gj = cells[:, 0] - lo[0] + 1, cells[:, 1] - lo[1] + 1
    seen = np.zeros(shape, bool)
    seen[gi, gj] = True
    height = np.zeros(shape, np.float32)
    height[gi, gj] = top
    # cells inside the outline that no view saw (a face turned away from every pair) are
    # part of the object: their height is interpolated from the cells around them
    footprint = ndimage.binary_fill_holes(seen)
    holes = footprint & ~seen
    if holes.any():
        height = cv2.inpaint(height, holes.astype(np.uint8), 2, cv2.INPAINT_TELEA)
    # the outline runs through the boundary cells: on average half of each is inside
    interior = ndimage.binary_erosion(footprint, structure=ndimage.generate_binary_structure(2, 1))
    share = np.where(interior, 1.0, 0.5)[footprint]
    area = float(np.sum(share)) * cell**2
    (_, _), _, angle_deg = cv2.minAreaRect(xyz[:, :2].astype(np.float32))
    t = np.radians(angle_deg)
    along = xyz[:, :2] @ np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    extent = np.percentile(along, 100 - trim_percent, axis=0) - np.percentile(
        along, trim_percent, axis=0)
    return ModelMeasurement(
        length_mm=float(extent.max()),
        width_mm=float(extent.min()),
        height_mm=float(top.max()),
        volume_mm3=float(np.sum(share * np.maximum(height[footprint], 0.0)) * cell**2),
        footprint_area_mm2=area,
        n_points=len(model),
    )
