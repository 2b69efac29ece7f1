"""Per-object measurements from a height map on the aligned belt grid."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numba
import numpy as np
from scipy import ndimage

from motionstereo.errors import InputError
from motionstereo.reconstruct.belt_contact import object_foot_mm
from motionstereo.stereo.result import FILLED, OUT_OF_RANGE

#: an object whose top reads this close to the searched height limit (or above) may be taller
HEIGHT_LIMIT_MARGIN_MM = 2.0
#: an object this share of whose pixels matched on an edge of the searched disparities
#: (``OUT_OF_RANGE``) is taller than the heights searched: its top matched nothing it could
#: reach and reads whatever fitted best below the limit (a 260 mm cylinder searched to 200 mm:
#: 2.8-9 % of its pixels, its top read 183-197 mm; searched to 300 mm: 0-0.3 %)
OUT_OF_RANGE_SHARE = 0.015
#: a footprint pixel this much below a pixel of its object within EDGE_REACH_PX is the far
#: side of an occluding edge: it is left out of the length and width
EDGE_JUMP_MM = 30.0
EDGE_REACH_PX = 3
#: with the pair's baseline known, the far side of an occluding edge reaches further: the
#: belt an object at height ``h`` hides in the earlier frame (an occluded band as wide as the
#: parallax of ``h`` above the belt) is filled with heights between the top's and the belt's,
#: and the matcher's window and smoothing fatten that band by up to this many px more (the
#: band's foot reached 17-19 px left of a 200 mm top whose parallax was 15 px, lab-sd)
OCCLUSION_FATTENING_PX = 6
#: the heights at which that reach is evaluated are this far apart, mm
OCCLUSION_LEVEL_STEP_MM = 10.0
#: ... and within it a pixel is on the far side only when it lies further below the level
#: than a face this steep (height over horizontal distance: 60 degrees) drops over the whole
#: reach: a sloping face (a pyramid's 56 degrees, a fish's back) is no occluding edge,
#: however coarse the pixels (the 6 px are 27 mm on the sea rig's SD grid)
STEEP_FACE_SLOPE = 1.73
#: another top of an object's heights counts as a second object (two objects read as one)
#: when the highest saddle joining it to the rest lies below this share of its own height...
SADDLE_SHARE = 0.5
#: ... and at least this far below it, mm ...
PEAK_PROMINENCE_MM = 10.0
#: ... and the part of it above that saddle covers at least this horizontal area, mm² (a
#: 20 mm square: a fish's head and hump, 10-20 % apart in height, never qualify; nor do a few
#: mismatched pixels)
PEAK_AREA_MM2 = 400.0
#: invalid pixels inside an object join what surrounds them unless they cover a square this
#: wide, mm (a gap that wide is no evidence that its sides are one object)
PEAK_HOLE_MM = 10.0
#: the maximum height is taken after a median filter of this size, px, so that a few
#: mismatched pixels at an occluding edge do not set it
PEAK_WINDOW_PX = 5
#: a flat top: at least FLAT_TOP_MIN_SHARE of an object's points (held up, after that
#: filter) read within FLAT_TOP_BAND_SHARE below its maximum; its height is then their
#: median, not the maximum of its noise (:func:`top_height_mm`). The band reaches from the
#: noise's tail to the top (oblique-sd's box: its maximum up to 7 % above its top's level);
#: the shares read: boxes 0.54-0.94, oblique-sd's cylinder (its side in view) 0.34-0.38,
#: pyramids 0.01-0.07, fish 0.01-0.24 (mixed-grey-sd's 40 mm fish the most)
FLAT_TOP_BAND_SHARE = 0.08
FLAT_TOP_MIN_SHARE = 0.30
#: ... and those points cover at least this horizontal area, mm² (a 45 mm square): a small
#: top is the matcher's dome, its level read low by its smoothing (a 50 mm cylinder 40 mm
#: tall on lab-sd: 810-950 mm² within 8 % of its maximum, their median 36.6-38.4 mm, the
#: maximum 39.0-40.6); a 60 mm box's top 3300-3600 mm² (median 200.0, maximum 201.8-204.4,
#: truth 200), oblique-sd's cylinder's 9300-10800, the boxes' 19500-31500
FLAT_TOP_MIN_AREA_MM2 = 2000.0
#: ... the band is at least this wide, mm: a low top's noise spreads wider than 8 % of its
#: height (a dark 80 x 60 x 25 mm box at 1280x720: its filtered top's heights 2 mm IQR, 0-15 %
#: of its points within 8 % of its maximum: read as no flat top, 28-30 mm high, its length
#: and width those of its footprint, 85-91 x 66-68 mm)
FLAT_TOP_MIN_BAND_MM = 3.0
#: ... and reaches down from the height that this much of the object's area reaches (mm²),
#: not from its highest point: a few mismatched patches by a top's edge stand over its
#: noise (a 40 mm box's top: 99 % of its filtered heights under 40.7-41.2 mm, its maximum
#: 42.2-43.7)
FLAT_TOP_REACH_AREA_MM2 = 50.0
#: the most steps that centre a flat top's level on its points (:func:`flat_top_level`)
_FLAT_TOP_CENTRING_STEPS = 20
#: a flat top's points (:func:`top_points`): its held-up points reading within this many of
#: its heights' spread (1.4826 MAD about its level, over the band above) of its level, and
#: at least :data:`TOP_MIN_TOLERANCE_MM` (noiseless heights)
TOP_SPREAD_SIGMAS = 2.0
TOP_MIN_TOLERANCE_MM = 0.5
#: an object stands under its flat top (its sides vertical, or hidden under it: a box, a
#: cylinder) when at least this share of its other points lie within the top's rectangle
#: seen from above; its length and width are then the top's (:func:`_outline_sides_mm`)
UNDER_TOP_SHARE = 0.95
#: a point at height ``h`` stands on what lies under it: in the aligned top-down image the
#: column from it down to the belt covers the segment from its pixel towards the nadir, as
#: long as ``h / Z_b`` of the pixel's distance from the nadir; a point whose segment, at
#: least this long (px), shows the belt (unlabelled pixels in view) over more than
#: ``1 - SUPPORT_SHARE`` of its length floats over belt the camera sees: a mismatch (a
#: plain belt's unpainted rim given the top's height, 70 px of belt under it on oblique-sd),
#: left out of the length, the width and the maximum height
SUPPORT_MIN_PX = 4.0
SUPPORT_SHARE = 0.5
#: points sampled along each segment
SUPPORT_SAMPLES = 16
#: ... and a point floats too where its column, this many px short of its foot, stands
#: among that belt (the pixel and its 8 neighbours): its foot lies 2 px or more in front of
#: what the camera sees of the object. Belt beside a 150 mm box's ends read at the face's
#: height or above (100-140 mm) and the face's foot read high put points 12-40 mm in front
#: of its near face on oblique-sd, their columns running up the labelled face (under half of
#: them over belt): the box read 186.5 mm across (150), 172.3 without them
SUPPORT_FOOT_PX = 1.0
#: an object whose seen feet (``foot_height_mm``) stand further than this from the belt, mm,
#: is not resting on it: resting objects read +1.8 to +3.3 mm there (the pyramids of lab-sd
#: and mixed-grey-sd: the label's edge 2-3 mm up) and -3.7 to +4.0 (oblique-sd's box, on a
#: plain belt); lab-sd's pyramid sliding with the travel at 10 mm/s (its copy's feet 12.1 mm
#: up) read +11.7 to +12.6, at 20 mm/s +22.8 to +24.4, at 5 mm/s +6.8 to +8.0 (not flagged)
FOOT_OFF_BELT_MM = 8.0
#: ... in at least this many of its pairs, and in this share of the pairs that see its feet,
#: all on the same side of the belt (consistently along its track: not a pair's mismatch)
FOOT_OFF_MIN_PAIRS = 3
FOOT_OFF_SHARE = 2.0 / 3.0
#: ... and read consistently: the interquartile range of all its feet under this share of
#: their median. An object sliding is its own scaled copy, whose feet stand at one height
#: (lab-sd's pyramid at 10 / 20 mm/s: +11.7..+12.6 / +22.8..+24.4 mm); a resting 260 mm
#: cylinder textured like the belt (mixed-grey-sd) read its curved face's feet +5..+45 mm,
#: pair by pair (interquartile range 31 of a median 28): the face's heights, not a slide
FOOT_OFF_MAX_SPREAD = 0.5
#: an object's labelled pixels below the footprint's threshold still belong to its footprint
#: where the mean height of its pixels in a square this wide around them, mm, stands at least
#: :data:`LOW_PART_MIN_MM` (a fish's tail fan 1.5-3 mm thick: as a region it stands clear of
#: the belt, though each pixel is within the matcher's noise of the threshold) and they join
#: the footprint through such pixels
LOW_PART_WINDOW_MM = 6.0
LOW_PART_MIN_MM = 1.0
#: ... and stand out of the footprint farther than this, px: a band along the whole outline
#: is the matcher's fattening (its window's half-width, 3 px) and a sloping base's foot, no
#: part of its own (mixed-grey-sd's pyramid read 1.5 mm longer with that band)
LOW_PART_BAND_PX = 5
#: ... over at least this area, mm² (a 20 mm square): a label grown from the heights (the
#: geometric foreground) holds spurs of belt noise a little above its grow threshold (true
#: height 0, read 2.3-2.7 mm over 16-94 px, 35-210 mm², on lab-grey-sd and mixed-grey-sd),
#: selected for standing high, which no window mean tells from a part; a tail fan or a fin
#: covers 800 mm² and more
LOW_PART_MIN_AREA_MM2 = 400.0


@dataclass(frozen=True)
class ObjectMeasurement:
    """Size of one object seen in one pair.

    Attributes:
        track_id: instance id (stable across pairs when tracked).
        length_mm, width_mm: sides of the minimum-area rectangle of the footprint seen from
            above (the belt-frame ``x, y`` of its points); of an object that stands under
            its flat top (a box, a cylinder: :func:`top_points`), of its top at its level,
            projected down.
        max_height_mm: highest point of the footprint after a small median filter (isolated
            mismatches do not set it), of the points not floating over the belt
            (:func:`unsupported_points`; all of them where every point floats).
        mean_height_mm: mean height over the footprint.
        volume_mm3: integral of height over the object's labelled pixels, each pixel
            covering its horizontal area at its height.
        footprint_area_mm2: horizontal area of the footprint.
        centroid_x_mm, centroid_y_mm: footprint centroid, belt frame.
        valid_fraction: fraction of the object's labelled pixels with a measured height.
        whole_in_view: the object touches neither the grid's border nor pixels outside
            ``in_view`` (the camera's field of view, and pixels without a counterpart in the
            pair's other frame): its size is not cut short.
        at_height_limit: its highest point reads at the top of the heights searched (the
            matcher's disparity range, ``height_limit_mm``), or, given the validity bits,
            :data:`OUT_OF_RANGE_SHARE` of its pixels matched on an edge of that range: it
            may be taller than measured, and its height and volume are then lower bounds.
        peaks: the separate tops of its heights (:func:`count_height_peaks`); 2 or more:
            two or more objects touching, read as one (their sizes are the union's), or
            heights broken by wrong matches or a wrong belt travel.
        outline_length_mm, outline_width_mm: the same rectangle's sides around all of its
            labelled points (the segmenter's outline), its parts too thin to stand clear of
            the belt's noise included: a fish's tail fin 0.5-1.5 mm thick, but also a
            shadow or a stain the outline took in. Where they exceed ``length_mm`` /
            ``width_mm`` much, the object has such a part (:func:`thin_parts_warning`).
            Not its pixels on the far side of an occluding edge
            (:func:`below_an_occluding_edge`): the belt beside a tall top, its points far
            from the object (a 60 x 150 mm cylinder at 1280x720 was outlined 61-118 mm
            long).
        foot_height_mm: the height at which its faces seen towards the camera meet the belt
            (:func:`~motionstereo.reconstruct.belt_contact.object_foot_mm`): about 0 for an
            object resting on the belt; None where no face is seen wide enough (or no nadir
            was given: a rig's pair, whose two views are simultaneous).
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
    whole_in_view: bool = True
    at_height_limit: bool = False
    peaks: int = 1
    foot_height_mm: float | None = None
    outline_length_mm: float | None = None
    outline_width_mm: float | None = None

    def to_dict(self) -> dict:
        """Plain dictionary (for CSV / JSON)."""
        return asdict(self)


def measure_objects(
    height_mm: np.ndarray,
    labels: np.ndarray,
    xyz_belt_mm: np.ndarray,
    *,
    px_per_mm: float,
    belt_distance_mm: float,
    min_height_mm: float = 3.0,
    min_area_px: int = 50,
    in_view: np.ndarray | None = None,
    height_limit_mm: float | None = None,
    validity: np.ndarray | None = None,
    baseline_mm: float | None = None,
    nadir_px: tuple[float, float] | None = None,
) -> list[ObjectMeasurement]:
    """Measure every labelled object of one pair.

    The footprint: labelled pixels ``min_height_mm`` or more above the belt, and thin low
    parts (:func:`low_parts`). Labels should be the objects' own outlines, a segmenter's
    mask less its margin (:func:`~motionstereo.segment.base.label_cores`).

    Sizes are taken from above, in the belt frame: the length and width come from the
    reconstructed ``x, y`` of the footprint's points, less those on the far side of an
    occluding edge (:func:`below_an_occluding_edge`: belt the matcher fattened the object
    onto) and those floating over belt the camera sees (:func:`unsupported_points`); counting
    pixels would magnify the outline by ``Z / (Z - h)`` at height ``h``. An object with a
    large flat top (:func:`flat_top_level`) standing over its other points takes its top's
    rectangle seen from above (:func:`_outline_sides_mm`).

    Args:
        height_mm: ``(H, W)`` height above the belt, NaN invalid.
        labels: ``(H, W)`` int instance labels, 0 = belt.
        xyz_belt_mm: ``(H, W, 3)`` belt-frame coordinates of each pixel's point, mm.
        px_per_mm: aligned scale on the belt: a pixel covers ``1 / px_per_mm**2`` mm² there.
        belt_distance_mm: camera centre to belt plane, mm; at height ``h`` a pixel covers
            ``((Z - h) / Z)**2`` of its belt area (for the footprint area and the volume).
        min_height_mm: pixels lower than this are not part of the object's footprint.
        min_area_px: objects with a smaller footprint are ignored.
        in_view: ``(H, W)`` bool, the pixels the camera sees (default: all).
        height_limit_mm: the highest height the match searched (None: no limit); an object
            whose highest point reads within :data:`HEIGHT_LIMIT_MARGIN_MM` of it, or above,
            is ``at_height_limit`` (the matcher clamps what it cannot reach there).
        validity: ``(H, W)`` validity bits of the pair (:mod:`motionstereo.stereo.result`);
            an object with :data:`OUT_OF_RANGE_SHARE` of its pixels ``OUT_OF_RANGE`` is
            ``at_height_limit`` (None: not checked).
        baseline_mm: the pair's baseline (belt travel, or the rig's), mm: sets the occluded
            band beside a tall top left out of the length and width (None: no band).
        nadir_px: ``(u, v)`` of the pixel below the camera centre on a top-down grid: the
            points floating over belt leave the length, width and maximum, and the feet
            are found (None: neither).

    Returns:
        One :class:`ObjectMeasurement` per object (``foot_height_mm`` given ``nadir_px``).

    Raises:
        InputError: shapes that disagree or settings out of range.
    """
    height_mm, labels = _checked_inputs(
        height_mm, labels, xyz_belt_mm, px_per_mm=px_per_mm, belt_distance_mm=belt_distance_mm,
        height_limit_mm=height_limit_mm, validity=validity, baseline_mm=baseline_mm,
        nadir_px=nadir_px)
    at = _MeasureSettings(
        px_per_mm=px_per_mm, belt_distance_mm=belt_distance_mm, min_height_mm=min_height_mm,
        min_area_px=min_area_px, in_view=in_view, height_limit_mm=height_limit_mm,
        validity=validity, nadir_px=nadir_px,
        edge=EdgeReach(px_per_mm, belt_distance_mm, baseline_mm),
        cut=labels_cut_by_view(labels, in_view))
    xyz = np.asarray(xyz_belt_mm)
    out = []
    reach = PEAK_WINDOW_PX // 2  # each box grown by it: the median sees what it would whole
    for track_id, box in ((i + 1, b) for i, b in enumerate(ndimage.find_objects(labels))
                          if b is not None):
        sub = tuple(slice(max(s.start - reach, 0), s.stop + reach) for s in box)
        measured = _measure_in_box(int(track_id), sub, height_mm, labels, xyz, at)
        if measured is not None:
            out.append(measured)
    return out


@dataclass(frozen=True)
class _MeasureSettings:
    """:func:`measure_objects`'s settings for each object, with the pair's occluding-edge
    reach (``edge``) and the labels cut by the camera's view (``cut``)."""

    px_per_mm: float
    belt_distance_mm: float
    min_height_mm: float
    min_area_px: int
    in_view: np.ndarray | None
    height_limit_mm: float | None
    validity: np.ndarray | None
    nadir_px: tuple[float, float] | None
    edge: EdgeReach
    cut: set[int]


def _measure_in_box(track_id: int, sub: tuple[slice, ...], height_mm: np.ndarray,
                    labels: np.ndarray, xyz: np.ndarray, at: _MeasureSettings
                    ) -> ObjectMeasurement | None:
    """:func:`measure_objects` for the object ``track_id`` in its box ``sub`` (grown by
    half the peak window), None where its footprint is smaller than ``at.min_area_px``."""
    region = labels[sub] == track_id
    height_sub = np.asarray(height_mm[sub], dtype=np.float64)
    h_sub = np.nan_to_num(height_sub, nan=0.0)
    above, area_mm2, foot = _footprint_in_box(h_sub, region, px_per_mm=at.px_per_mm,
                                              belt_distance_mm=at.belt_distance_mm,
                                              min_height_mm=at.min_height_mm)
    if foot.sum() < at.min_area_px:
        return None
    xy = xyz[sub][foot][:, :2].astype(np.float64)
    floating = _floating_in_box(foot, sub, h_sub, labels, at.nadir_px, at.belt_distance_mm,
                                at.in_view)
    top_mm, level_mm = _top_in_box(h_sub, region, foot & ~floating
                                   if (foot & ~floating).any() else foot, area_mm2)
    own_height = np.where(region, h_sub, 0.0)
    far_side = below_an_occluding_edge(own_height, at.edge)
    a, b = _outline_sides_mm(xyz[sub], (foot & ~floating, foot), own_height, far_side,
                             at.min_area_px, at.edge, level_mm)
    limited = _at_height_limit(top_mm, at.height_limit_mm, None if at.validity is None
                               else np.asarray(at.validity)[sub][region])
    outline = _outline_of_region(xyz[sub], region & ~far_side)
    return ObjectMeasurement(
        track_id=track_id, length_mm=float(max(a, b)), width_mm=float(min(a, b)),
        max_height_mm=top_mm, mean_height_mm=float(np.mean(height_sub[foot])),
        volume_mm3=float(np.sum((above * area_mm2)[region])),
        footprint_area_mm2=float(np.sum(area_mm2[foot])),
        centroid_x_mm=float(np.mean(xy[:, 0])), centroid_y_mm=float(np.mean(xy[:, 1])),
        valid_fraction=float(np.isfinite(height_sub[region]).mean()),
        whole_in_view=track_id not in at.cut, at_height_limit=bool(limited),
        peaks=count_height_peaks(height_sub, region, px_per_mm=at.px_per_mm,
                                 min_height_mm=at.min_height_mm),
        foot_height_mm=_foot_in_box(height_sub, labels, sub, track_id,
                                    (at.in_view, at.validity), at.nadir_px,
                                    at.belt_distance_mm),
        outline_length_mm=max(outline, default=None),
        outline_width_mm=min(outline, default=None),
    )


def _footprint_in_box(height_mm: np.ndarray, region: np.ndarray, *, px_per_mm: float,
                      belt_distance_mm: float, min_height_mm: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An object's heights held to ``[0, Z]`` (``height_mm``: NaN as 0), the horizontal
    area in mm² each pixel's patch covers at its height (less nearer the camera: ``((Z - h)
    / Z)**2`` of its belt area), and its footprint: its pixels (``region``) at least
    ``min_height_mm`` high and its thin low parts (:func:`low_parts`)."""
    above = np.clip(height_mm, 0.0, belt_distance_mm)
    area_mm2 = (1.0 / px_per_mm**2) * ((belt_distance_mm - above) / belt_distance_mm) ** 2
    foot = region & (height_mm >= min_height_mm)
    foot |= low_parts(height_mm, region, foot, px_per_mm=px_per_mm)
    return above, area_mm2, foot


def _top_in_box(height_mm: np.ndarray, region: np.ndarray, held: np.ndarray,
                area_mm2: np.ndarray) -> tuple[float, float | None]:
    """:func:`top_height_mm` of an object in its box, and its flat top's level
    (:func:`flat_top_level`, None: none): its heights (``height_mm``, NaN as 0)
    median-filtered over :data:`PEAK_WINDOW_PX` (only its own, ``region``: the belt around
    it reads 0), at its ``held`` points, each covering ``area_mm2``."""
    peak = cv2.medianBlur(np.where(region, height_mm, 0.0).astype(np.float32), PEAK_WINDOW_PX)
    level = flat_top_level(peak[held], area_mm2[held])
    return (float(peak[held].max()) if level is None else level), level


def top_height_mm(peak_mm: np.ndarray, area_mm2: np.ndarray | None = None, *,
                  band_share: float = FLAT_TOP_BAND_SHARE,
                  min_share: float = FLAT_TOP_MIN_SHARE,
                  min_area_mm2: float = FLAT_TOP_MIN_AREA_MM2) -> float:
    """An object's highest point from its heights after the median filter (``peak_mm``,
    the points held up, any shape), robust to a flat top's noise.

    The maximum, unless the object has a large flat top (:func:`flat_top_level`): then the
    maximum is that top's noise (the top's highest filtered pixel), and the top's level is
    the median of the points near it. A pointed or rounded top has few points that close to
    its maximum (a pyramid's apex: about ``band_share**2`` of its footprint; a round body's
    back: about ``2 band_share``), and keeps its maximum, as does a small top.

    Raises:
        InputError: no heights, or areas that do not match them.
    """
    level = flat_top_level(peak_mm, area_mm2, band_share=band_share, min_share=min_share,
                           min_area_mm2=min_area_mm2)
    return float(np.max(peak_mm)) if level is None else level


def flat_top_band_mm(level_mm: float, band_share: float = FLAT_TOP_BAND_SHARE) -> float:
    """How far from a flat top's level (mm) its noise reaches: ``band_share`` of it, at
    least :data:`FLAT_TOP_MIN_BAND_MM`."""
    return max(band_share * level_mm, FLAT_TOP_MIN_BAND_MM)


def flat_top_level(peak_mm: np.ndarray, area_mm2: np.ndarray | None = None, *,
                   band_share: float = FLAT_TOP_BAND_SHARE,
                   min_share: float = FLAT_TOP_MIN_SHARE,
                   min_area_mm2: float = FLAT_TOP_MIN_AREA_MM2) -> float | None:
    """The level of an object's large flat top, from its heights after the median filter
    (``peak_mm``, the points held up): at least ``min_share`` of its points within half the
    band (:func:`flat_top_band_mm`) of the top's level, covering ``min_area_mm2`` or more
    (``area_mm2``: each point's horizontal area; None: no area test). The level: the median
    of the points within the band below the object's reach (the height
    :data:`FLAT_TOP_REACH_AREA_MM2` of its area reaches; with no areas, its maximum),
    centred on the points within half the band of it until it stays (a reach stands over
    the top's noise: below it, the median is that of the noise's upper half, and the top's
    noise can spread wider than the band). None where the object has no such top (or its
    reach is 0 or less).

    Raises:
        InputError: no heights, or areas that do not match them.
    """
    values = np.asarray(peak_mm, dtype=np.float64).ravel()
    if values.size == 0:
        raise InputError("top_height_mm: no heights")
    areas = None if area_mm2 is None else np.asarray(area_mm2, dtype=np.float64).ravel()
    if areas is not None and areas.shape != values.shape:
        raise InputError(f"top_height_mm: {areas.size} areas for {values.size} heights")
    top = float(values.max()) if areas is None else _reach_mm(values, areas)
    if top <= 0:
        return None
    band = flat_top_band_mm(top, band_share)
    level = float(np.median(values[values >= top - band]))
    for _ in range(_FLAT_TOP_CENTRING_STEPS):
        centred = np.abs(values - level) <= 0.5 * band
        step = float(np.median(values[centred])) - level
        level += step
        if abs(step) < 0.01:
            break
    centred = np.abs(values - level) <= 0.5 * band
    if centred.sum() < min_share * values.size or (
            areas is not None and float(areas[centred].sum()) < min_area_mm2):
        return None
    return level


def _reach_mm(values: np.ndarray, areas: np.ndarray) -> float:
    """The height that :data:`FLAT_TOP_REACH_AREA_MM2` of the points' area reaches or
    exceeds (the lowest point's where they cover less)."""
    order = np.argsort(values)[::-1]
    covered = np.cumsum(areas[order])
    k = int(np.searchsorted(covered, FLAT_TOP_REACH_AREA_MM2))
    return float(values[order[min(k, values.size - 1)]])


def _foot_in_box(height_mm: np.ndarray, labels: np.ndarray, box: tuple[slice, ...],
                 track_id: int, seen: tuple[np.ndarray | None, np.ndarray | None],
                 nadir_px: tuple[float, float] | None, belt_distance_mm: float
                 ) -> float | None:
    """:func:`~motionstereo.reconstruct.belt_contact.object_foot_mm` of object ``track_id``
    in the ``box`` of the grid (``height_mm``: its heights there, NaN invalid), on its
    measured heights only (``seen``: the grid's ``in_view`` and the pair's validity bits,
    either None: all; heights the matcher filled in or clamped at an end of its search are
    no foot: on the `sea` digest clip a resting fish's filled pixels read 70 mm below the
    belt in 3 of 5 pairs); None without ``nadir_px``."""
    if nadir_px is None:
        return None
    in_view, validity = seen
    own = labels[box]
    belt = own == 0
    if in_view is not None:
        belt &= np.asarray(in_view, bool)[box]
    if validity is not None:
        unmeasured = (np.asarray(validity)[box] & int(FILLED | OUT_OF_RANGE)) != 0
        height_mm = np.where(unmeasured, np.nan, height_mm)
    nadir = (float(nadir_px[0]) - box[1].start, float(nadir_px[1]) - box[0].start)
    foot = object_foot_mm(height_mm, own == track_id, belt, nadir, belt_distance_mm)
    return None if foot is None else float(foot)


def low_parts(height_mm: np.ndarray, region: np.ndarray, foot: np.ndarray, *,
              px_per_mm: float, window_mm: float = LOW_PART_WINDOW_MM,
              min_mean_mm: float = LOW_PART_MIN_MM, band_px: int | None = LOW_PART_BAND_PX,
              min_area_mm2: float = LOW_PART_MIN_AREA_MM2) -> np.ndarray:
    """An object's low parts: its labelled pixels outside the footprint ``foot`` whose
    neighbourhood stands above the belt as a region.

    A pixel counts when its own height is above 0 and the mean height of the ``region``
    pixels outside ``foot`` in the ``window_mm`` square around it is at least
    ``min_mean_mm`` (the low pixels among themselves: a tall part beside the label's belt
    margin does not lift it), and it joins ``foot`` (8-connected) through such pixels. A
    thin tail or fin (1.5-3 mm) read without bias scatters around a single pixel's threshold
    of 3 mm, so only its noise would reach the footprint; as a region it stands clear of
    the belt, which (the label's margin, its rims) reads about 0 over a window. Of those,
    only parts that reach farther than ``band_px`` from the footprint count, with the
    pixels joining them to it, over at least ``min_area_mm2``: a band along the whole
    outline is the matcher's fattening and a sloping base's foot, and would only widen the
    object; a small spur is the belt's noise (a label grown from the heights holds them).

    Args:
        height_mm: ``(h, w)`` heights (no NaN: 0 where invalid).
        region: ``(h, w)`` bool, the object's labelled pixels.
        foot: ``(h, w)`` bool, its footprint so far (``region`` above the threshold).
        px_per_mm: aligned pixels per mm on the belt.
        window_mm: the window's side, mm (at least 3 px, odd).
        min_mean_mm: the mean height over the window a low part stands at, at least, mm.
        band_px: how far from ``foot`` a low part must reach, px (None: any, and no area
            test).
        min_area_mm2: the least area of a low part (with its neck), mm² on the belt.

    Returns:
        ``(h, w)`` bool, the low parts (none of ``foot``).
    """
    if not foot.any():
        return np.zeros(foot.shape, bool)
    side = max(3, 2 * round(window_mm * px_per_mm / 2) + 1)
    rest = region & ~foot  # judged among themselves: a tall part beside them does not count
    h = np.where(rest, height_mm, 0.0).astype(np.float32)
    k = (side, side)
    total = cv2.boxFilter(h, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    count = cv2.boxFilter(rest.astype(np.float32), -1, k, normalize=False,
                          borderType=cv2.BORDER_CONSTANT)
    low = rest & (h > 0) & (total >= min_mean_mm * np.maximum(count, 1.0))
    if not low.any():
        return low
    n, parts = cv2.connectedComponents((low | foot).astype(np.uint8), connectivity=8)
    joined = np.zeros(n, bool)
    joined[np.unique(parts[foot])] = True
    joined[0] = False
    low &= joined[parts]
    if band_px is None or not low.any():
        return low
    # only what stands out of the footprint farther than a band along its outline (a sloping
    # base, the matcher's fattening): a tail or a fin, with the neck joining it to the foot
    near = cv2.distanceTransform((~foot).astype(np.uint8), cv2.DIST_L2, 3) <= band_px
    far = low & ~near
    if not far.any():
        return np.zeros(foot.shape, bool)
    reach = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band_px + 3,) * 2)
    neck = low & near & cv2.dilate(far.astype(np.uint8), reach).astype(bool)
    parts_px = far | neck
    _, pieces, stats, _ = cv2.connectedComponentsWithStats(parts_px.astype(np.uint8),
                                                           connectivity=8)
    large = stats[:, cv2.CC_STAT_AREA] >= min_area_mm2 * px_per_mm**2
    large[0] = False
    return parts_px & large[pieces]


def count_height_peaks(height_mm: np.ndarray, region: np.ndarray, *, px_per_mm: float,
                       min_height_mm: float = 3.0) -> int:
    """How many separate tops one object's heights hold: 2 or more says two or more objects
    touching (or joined by a band of wrong heights) were labelled as one, or its heights are
    broken.

    A top counts when the pixels of the object above the highest saddle ``s`` that joins it
    to a higher top (8-connected; for the highest top, or one that never joins, ``s`` is
    ``min_height_mm``) cover :data:`PEAK_AREA_MM2`, its highest point ``m`` stands at least
    :data:`PEAK_PROMINENCE_MM` above ``s``, and ``s`` is at most :data:`SADDLE_SHARE` of
    ``m``: a saddle much lower than both tops, in mm and relative to each top's own height,
    so a 40 mm fish's head and hump, a pyramid or a cylinder stay one, and a 150 mm box and a
    250 mm cylinder touching by a 60 mm ramp are two. The heights are median-filtered (5 px)
    first; invalid pixels take the highest height around them unless they hold a square
    :data:`PEAK_HOLE_MM` wide (a gap that wide is no evidence of one object).

    Args:
        height_mm: ``(h, w)`` heights around the object, NaN invalid.
        region: ``(h, w)`` bool, the object's labelled pixels.
        px_per_mm: aligned pixels per mm on the belt (for the areas).
        min_height_mm: the lowest height looked at (the footprint's threshold).

    Returns:
        The number of tops (1 for an object with one, or too small or low to have two).
    """
    region = np.asarray(region, bool)
    raw = np.asarray(height_mm, dtype=np.float64)
    h = cv2.medianBlur(np.where(region, np.nan_to_num(raw, nan=0.0), 0.0).astype(np.float32), 5)
    top = float(h[region].max()) if region.any() else 0.0
    start = max(float(min_height_mm), 1.0)
    if SADDLE_SHARE * top < start or top - start < PEAK_PROMINENCE_MM:
        return 1
    hole = region & ~np.isfinite(raw)
    if hole.any():  # narrow holes take the heights around them, wide ones stay low
        side = max(3, round(PEAK_HOLE_MM * px_per_mm))
        hole &= ~cv2.morphologyEx(hole.astype(np.uint8), cv2.MORPH_OPEN,
                                  np.ones((side, side), np.uint8)).astype(bool)
        grown = np.where(hole, 0.0, h).astype(np.float32)
        for _ in range(side):
            grown = np.where(hole, np.maximum(grown, cv2.dilate(grown, np.ones((3, 3)))), h)
        h = np.where(hole, grown, h).astype(np.float32)
    inside = region & (h >= start)
    pixels = np.flatnonzero(inside)
    order = pixels[np.argsort(-h.ravel()[pixels], kind="stable")]
    return max(1, int(_significant_tops(h, inside, order, start,
                                        PEAK_AREA_MM2 * px_per_mm**2, PEAK_PROMINENCE_MM,
                                        SADDLE_SHARE)))


@numba.njit(cache=True, nogil=True)
def _significant_tops(h: np.ndarray, inside: np.ndarray, order: np.ndarray, start: float,
                      min_area_px: float, prominence: float, share: float) -> int:
    """The tops of :func:`count_height_peaks`: pixels joined highest first (union-find);
    where two parts meet, the one with the lower top ends there, counted if significant."""
    rows, cols = h.shape
    parent = np.full(rows * cols, -1, np.int64)  # -1: not reached yet
    size = np.zeros(rows * cols, np.int64)
    peak = np.zeros(rows * cols, np.float64)
    count = 0
    for p in order:
        r, c = p // cols, p % cols
        level = h[r, c]
        parent[p], size[p], peak[p] = p, 1, level
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                rr, cc = r + dr, c + dc
                if (dr == 0 and dc == 0) or rr < 0 or cc < 0 or rr >= rows or cc >= cols:
                    continue
                q = rr * cols + cc
                if parent[q] < 0 or not inside[rr, cc]:
                    continue
                a, b = _root(parent, p), _root(parent, q)
                if a == b:
                    continue
                low, high = (a, b) if peak[a] < peak[b] else (b, a)
                if (size[low] >= min_area_px and peak[low] - level >= prominence
                        and level <= share * peak[low]):
                    count += 1
                parent[low] = high
                size[high] += size[low]
    for p in order:  # the parts that never joined another, seen from the lowest level
        if parent[p] == p and size[p] >= min_area_px and peak[p] - start >= prominence \
                and start <= share * peak[p]:
            count += 1
    return count


@numba.njit(cache=True, nogil=True, inline="always")
def _root(parent: np.ndarray, p: int) -> int:
    while parent[p] != p:
        parent[p] = parent[parent[p]]
        p = parent[p]
    return p


def objects_of_tracks(tracks: list[int]) -> str:
    """``"N object(s) (track a, b, ...)"`` for a warning: the first eight track ids, sorted."""
    tracks = sorted(tracks)
    return (f"{len(tracks)} object(s) (track {', '.join(map(str, tracks[:8]))}"
            f"{', ...' if len(tracks) > 8 else ''})")


def merged_objects_warning(records: list[dict]) -> str | None:
    """The run's warning about objects whose heights hold two or more tops
    (:func:`count_height_peaks`: objects touching, read as one, or heights broken), from its
    pair records (``pairs/<pair>.json``); None when there is none."""
    merged: dict[int, int] = {}  # track -> its pairs with two or more tops
    pairs = 0
    for record in records:
        found = {int(o["track_id"]) for o in record.get("objects", [])
                 if int(o.get("peaks", 1)) >= 2}
        pairs += bool(found)
        for tid in found:
            merged[tid] = merged.get(tid, 0) + 1
    if not merged:
        return None
    return (f"{objects_of_tracks(list(merged))} hold two or more separate tops in "
            f"{pairs} pair(s): objects touching, or joined by a band of wrong heights, "
            "measured as one (their sizes are those of the union), or an object whose "
            "heights are broken (a wrong belt travel, mismatches); its sizes are not to be "
            "trusted there (see the peaks column of objects.csv, merged_pairs of tracks.csv)")


def never_whole_warning(records: list[dict]) -> str | None:
    """The run's warning about objects seen whole in none of their pairs (cut in each by the
    view's edge, the other frame's edge, the belt's edge or the clip's start or end), from
    its pair records (``pairs/<pair>.json``); None when every object is whole somewhere.

    Their per-pair sizes are those of a part, ``tracks.csv`` leaves their sizes empty, and a
    model fused from their parts is only as complete as what was seen."""
    seen: set[int] = set()
    whole: set[int] = set()
    for record in records:
        for o in record.get("objects", []):
            seen.add(int(o["track_id"]))
            if o.get("whole_in_view", True):
                whole.add(int(o["track_id"]))
    cut = seen - whole
    if not cut:
        return None
    return (f"{objects_of_tracks(list(cut))} are seen whole in none of their pairs (cut by "
            "the view's edge, the belt's edge, or the clip's start or end): their sizes are "
            "those of a part (whole_in_view in objects.csv, whole_views in tracks.csv)")


#: an object whose outline (all its labelled points) is longer than its footprint (its
#: points standing clear of the belt) by this share and :data:`THIN_PART_MIN_MM` in most of
#: the pairs that see it whole has a part too thin to measure: an 80 x 18 x 10 mm fish on
#: lab-sd, its tail fan 0.5-1.5 mm thick, read 43-81 mm long (median 52) and 91 mm outlined
#: with the margin, 82 without; the clean clips' objects 0-2 %
THIN_PART_MIN_SHARE = 0.12
THIN_PART_MIN_MM = 6.0


def thin_parts_warning(records: list[dict]) -> str | None:
    """The run's warning about objects with parts too thin for their heights to tell from
    the belt (a fish's tail fin), or an outline that took in something flat beside them (a
    shadow, a stain), from its pair records (``pairs/<pair>.json``): their outline is longer
    than their footprint (``outline_length_mm`` against ``length_mm``, by
    :data:`THIN_PART_MIN_SHARE` and :data:`THIN_PART_MIN_MM`) in at least half of the pairs
    that see them whole (an object never seen whole is warned about as such,
    :func:`never_whole_warning`: a cut outline says nothing); None when there is none."""
    whole: dict[int, list[bool]] = {}
    for record in records:
        for o in record.get("objects", []):
            outline, length = o.get("outline_length_mm"), o.get("length_mm")
            if outline is None or length is None or not o.get("whole_in_view", True):
                continue
            whole.setdefault(int(o["track_id"]), []).append(
                outline - length >= THIN_PART_MIN_MM
                and outline >= (1.0 + THIN_PART_MIN_SHARE) * length)
    thin = [tid for tid, longer in whole.items() if 2 * sum(longer) >= len(longer)]
    if not thin:
        return None
    return (f"{objects_of_tracks(thin)} have an outline longer than the part of them that "
            "stands clear of the belt: a part too thin for its height to be measured (a "
            "fish's tail fin: the object is then as long as its outline) or something flat "
            "the outline took in (a shadow, a stain: then as long as measured); length_mm "
            "is the part standing clear, outline_length_mm the outline (objects.csv)")


def track_feet(records: list[dict]) -> dict[int, list[float]]:
    """Each track's ``foot_height_mm`` over the pairs that see its feet (pair records, in
    order); tracks whose feet no pair sees are absent."""
    feet: dict[int, list[float]] = {}
    for record in records:
        for o in record.get("objects", []):
            value = o.get("foot_height_mm")
            if isinstance(value, int | float) and math.isfinite(value):
                feet.setdefault(int(o["track_id"]), []).append(float(value))
    return feet


def tracks_off_belt(records: list[dict]) -> dict[int, float]:
    """The objects whose seen feet stand clearly off the belt along their track: not resting
    on it (sliding over it, or heights wrong), from the run's pair records
    (``pairs/<pair>.json``, their objects' ``foot_height_mm``).

    A track counts when its feet read more than :data:`FOOT_OFF_BELT_MM` off the belt, on
    the same side, in at least :data:`FOOT_OFF_MIN_PAIRS` pairs and :data:`FOOT_OFF_SHARE`
    of the pairs in which they are seen, and its feet agree (their interquartile range under
    :data:`FOOT_OFF_MAX_SPREAD` of their median's size).

    Returns:
        ``{track id: the median of its feet's heights over the pairs that see them, mm}``.
    """
    off = {}
    for tid, values in track_feet(records).items():
        v = np.asarray(values)
        above, below = v[v > FOOT_OFF_BELT_MM], v[v < -FOOT_OFF_BELT_MM]
        stand = above if above.size >= below.size else below
        if not (stand.size >= FOOT_OFF_MIN_PAIRS and stand.size >= FOOT_OFF_SHARE * v.size):
            continue
        q25, q50, q75 = np.percentile(v, [25, 50, 75])
        if q75 - q25 < FOOT_OFF_MAX_SPREAD * abs(q50):
            off[tid] = float(np.median(v))
    return off


def off_belt_warning(off: dict[int, float]) -> str | None:
    """The run's warning about the objects :func:`tracks_off_belt` found; None when none."""
    if not off:
        return None
    feet = ", ".join(f"{off[t]:+.0f}" for t in sorted(off)[:8])
    return (f"{objects_of_tracks(list(off))} do not rest on the belt: where their faces meet "
            f"it, their feet read {feet} mm off it along their tracks (the median over the "
            "pairs that show them): sliding over the belt (with the travel: read too tall "
            "and too small; back: too low), or heights wrong; their sizes are not to be "
            "trusted and none of their views counts as whole (resting_on_belt and "
            "foot_height_mm in objects.csv and tracks.csv)")


def _outline_sides_mm(xyz_box_mm: np.ndarray, feet: tuple[np.ndarray, np.ndarray],
                      own_height_mm: np.ndarray, far_side: np.ndarray, min_area_px: int,
                      edge: EdgeReach, level_mm: float | None = None) -> tuple[float, float]:
    """Sides (mm) of the smallest rectangle around the belt-frame ``x, y`` of an object's
    footprint (``feet``: its box's ``(h, w)`` bool without the floating points, and whole),
    less the pixels on the far side of an occluding edge (``far_side``,
    :func:`below_an_occluding_edge`; unless fewer than ``min_area_px`` are left: then the
    whole footprint); ``own_height_mm`` is its heights, 0 elsewhere.

    Given a flat top's level ``level_mm``, an object whose other points stand under its top
    (:data:`UNDER_TOP_SHARE` of them within the top's rectangle, :func:`top_points`) takes
    the top's rectangle: its top seen from above, projected down, its points placed at the
    top's level along their rays. A height error moves a point along its ray, and the
    outermost of a seen face's noise, or of a top edge read low, set the rectangle around all
    of them (oblique-sd's box: 4.6-9.4 mm a side, the medians over its test's pairs). The
    points not under the top that form a part of ``min_area_px`` or more (a low plate joined
    to a box) stay in the rectangle with it. A face's noise forms such a part now and then:
    on oblique-sd's 64 frames 4 parts of 63-94 px in 3 of 103 views (one box view 9 mm
    wider, two cylinder views 8 and 13 mm longer; the medians moved 0.1-0.3 mm); they read
    as slopes (17-60 deg, 3-5 mm off their plane), but a flap on the belt may slope too:
    no surface test tells them apart."""
    foot, whole_foot = feet
    outline = foot & ~far_side
    if outline.sum() < min_area_px:
        outline = whole_foot
    rect = cv2.minAreaRect(xyz_box_mm[outline][:, :2].astype(np.float32))
    if level_mm is not None:
        top, spread_mm = top_points(own_height_mm, outline, level_mm)
        if top.sum() >= min_area_px:
            z = edge.belt_distance_mm
            top_xy = _top_seen_from_above(xyz_box_mm[top], level_mm, z)
            top_rect = cv2.minAreaRect(top_xy)
            rest = outline & ~top
            under = _under_top(xyz_box_mm[rest].astype(np.float64), top_rect, level_mm,
                               spread_mm, z)
            if not under.size or np.mean(under) >= UNDER_TOP_SHARE:
                beside = np.zeros_like(rest)
                beside[rest] = ~under
                parts = _parts_of_at_least(beside, min_area_px)
                rect = cv2.minAreaRect(np.concatenate(
                    [cv2.boxPoints(top_rect), xyz_box_mm[parts][:, :2]]).astype(np.float32))
    (_, _), (a, b), _ = rect
    return float(a), float(b)


def _parts_of_at_least(mask: np.ndarray, min_area_px: int) -> np.ndarray:
    """``(h, w)`` bool: the 8-connected parts of ``mask`` of at least ``min_area_px`` pixels
    (a part of an object beside its top, such as a low plate joined to a box: the scattered
    noise of its faces and of its top's edges read low stays out)."""
    if mask.sum() < min_area_px:
        return np.zeros_like(mask)
    n, parts, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8),
                                                          connectivity=8)
    big = np.zeros(n, bool)
    big[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area_px
    return big[parts]


def top_points(height_mm: np.ndarray, held: np.ndarray, level_mm: float
               ) -> tuple[np.ndarray, float]:
    """A flat top's points: the ``held`` points reading within :data:`TOP_SPREAD_SIGMAS` of
    the top's spread of its level (the spread: 1.4826 times the median absolute deviation
    about ``level_mm`` of the held heights within the band of it, :func:`flat_top_band_mm`,
    and at least :data:`TOP_MIN_TOLERANCE_MM` wide), the largest 8-connected part of them.

    The spread is the matcher's noise on the top; the band leaves out the upper part of a
    face the camera sees below the top's edge (a box's, seen obliquely), whose points,
    placed at the top's level, would stand in front of the face.

    Args:
        height_mm: ``(h, w)`` the object's heights (no NaN).
        held: ``(h, w)`` bool, its points held up (the outline measured).
        level_mm: the flat top's level (:func:`flat_top_level`).

    Returns:
        ``(h, w)`` bool, and the spread, mm.
    """
    h = np.asarray(height_mm, np.float64)
    band = held & (np.abs(h - level_mm) <= flat_top_band_mm(level_mm))
    if not band.any():
        return band, 0.0
    spread = 1.4826 * float(np.median(np.abs(h[band] - level_mm)))
    near = band & (np.abs(h - level_mm) <= max(TOP_SPREAD_SIGMAS * spread,
                                                TOP_MIN_TOLERANCE_MM))
    n, parts = cv2.connectedComponents(near.astype(np.uint8), connectivity=8)
    if n > 2:
        near = parts == 1 + int(np.argmax(np.bincount(parts[near])[1:]))
    return near, spread


def _under_top(xyz_mm: np.ndarray, top_rect: tuple, level_mm: float, spread_mm: float,
               belt_distance_mm: float) -> np.ndarray:
    """Whether each point (``(n, 3)`` belt frame) stands under a flat top (its rectangle
    ``top_rect`` at ``level_mm``): it lies within the rectangle, or its ray at the top's
    level does (the top's edge read low: a low height moves a point along its ray away
    from the camera), either within the sideways shift a height error of
    :data:`TOP_SPREAD_SIGMAS` times the top's ``spread_mm`` gives it (``|x, y| / (Z - h)``
    mm a mm). A point of a face sloping out below the top (a frustum, a pile) lies further
    out at both."""
    z = belt_distance_mm
    h = np.clip(np.nan_to_num(xyz_mm[:, 2]), 0.0, 0.95 * z)
    shift_mm = (TOP_SPREAD_SIGMAS * max(spread_mm, TOP_MIN_TOLERANCE_MM)
                * np.hypot(xyz_mm[:, 0], xyz_mm[:, 1]) / (z - h))
    seen = _outside_rect_mm(xyz_mm[:, :2], top_rect)
    raised = _outside_rect_mm(at_level_mm(xyz_mm, level_mm, z), top_rect)
    return np.minimum(seen, raised) <= shift_mm


def _top_seen_from_above(xyz_mm: np.ndarray, level_mm: float, belt_distance_mm: float
                         ) -> np.ndarray:
    """``(n, 2)`` float32 belt-frame ``x, y`` of a flat top's points (``(n, 3)``): at the
    top's level along their rays (:func:`at_level_mm`), except a point reading below the
    level on a side of the top that faces the nadir (the nadir lies ahead of it, seen from
    the top's centre): there a face below the top's edge is in view, and a point that low
    may be on it, where it was measured (at the level it would stand in front of the face)."""
    p = np.asarray(xyz_mm, np.float64)
    xy = at_level_mm(p, level_mm, belt_distance_mm)
    centre = p[:, :2].mean(axis=0)
    out = p[:, :2] - centre
    faces_nadir = np.einsum("ij,ij->i", out, -p[:, :2]) > 0.0  # the nadir is (0, 0)
    keep = faces_nadir & (p[:, 2] < level_mm)
    xy[keep] = p[keep, :2]
    return xy


def at_level_mm(xyz_mm: np.ndarray, level_mm: float, belt_distance_mm: float) -> np.ndarray:
    """``(n, 2)`` float32 belt-frame ``x, y`` of points ``xyz_mm`` (``(n, 3)``, their
    heights in ``z``) moved along their rays to ``level_mm``: the camera centre stands
    ``belt_distance_mm`` above the belt frame's origin, so a point at height ``h`` seen
    where the ray meets ``level_mm`` lies at ``(x, y) (Z - level) / (Z - h)``."""
    p = np.asarray(xyz_mm, np.float64)
    scale = (belt_distance_mm - level_mm) / np.maximum(belt_distance_mm - p[:, 2], 1e-9)
    return (p[:, :2] * scale[:, None]).astype(np.float32)


def _outside_rect_mm(xy_mm: np.ndarray, rect: tuple) -> np.ndarray:
    """How far each point ``xy_mm`` (``(n, 2)``) lies outside the rotated rectangle ``rect``
    (``cv2.minAreaRect``'s), mm along its axes; 0 or less inside."""
    (cx, cy), (w, h), angle = rect
    t = math.radians(angle)
    axes = np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])
    q = (np.asarray(xy_mm, np.float64) - (cx, cy)) @ axes.T
    return np.maximum(np.abs(q[:, 0]) - w / 2.0, np.abs(q[:, 1]) - h / 2.0)


def _outline_of_region(xyz_box_mm: np.ndarray, region: np.ndarray) -> tuple[float, ...]:
    """Sides (mm) of the smallest rectangle around the belt-frame ``x, y`` of all of an
    object's labelled points with a position (``region``: its box's ``(h, w)`` bool); empty
    where fewer than 3 have one."""
    xy = xyz_box_mm[region][:, :2].astype(np.float32)
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(xy) < 3:
        return ()
    (_, _), (a, b), _ = cv2.minAreaRect(xy)
    return float(a), float(b)


def _floating_in_box(foot: np.ndarray, box: tuple[slice, ...], height_mm: np.ndarray,
                     labels: np.ndarray, nadir_px: tuple[float, float] | None,
                     belt_distance_mm: float, in_view: np.ndarray | None) -> np.ndarray:
    """:func:`unsupported_points` of an object's footprint ``foot`` in the ``box`` of the
    grid (its ``height_mm`` there), as a bool image of the box; none without ``nadir_px``."""
    floating = np.zeros_like(foot)
    if nadir_px is None:
        return floating
    rows, cols = np.nonzero(foot)
    floating[rows, cols] = unsupported_points(
        np.stack([rows + box[0].start, cols + box[1].start], axis=1), height_mm[foot],
        labels, nadir_px, belt_distance_mm, in_view)
    return floating


def unsupported_points(pixels_rc: np.ndarray, height_mm: np.ndarray, labels: np.ndarray,
                       nadir_px: tuple[float, float], belt_distance_mm: float,
                       in_view: np.ndarray | None = None) -> np.ndarray:
    """Which of an object's points float over belt the camera sees.

    On a top-down grid (pixels map to the belt plane by a scale and a shift) a point at
    height ``h`` seen at pixel ``P`` lies above the belt point whose pixel is
    ``G = n + (P - n) (Z - h) / Z`` (``n``: the nadir's pixel). An object rests on the belt:
    the column under its point, from ``h`` down to the belt, projects onto the segment from
    ``P`` to ``G``, so the camera sees the object (its label, or another object before it)
    all along it. Where it sees belt instead (unlabelled pixels in view) over more than
    ``1 - SUPPORT_SHARE`` of a segment at least :data:`SUPPORT_MIN_PX` long, the height is
    wrong: a plain belt's unpainted rim that the match gave the top's height (oblique-sd:
    the belt at a 150 mm box's near foot read 130 mm, its points 115 mm before the box).
    A point floats too where its column's foot stands on that belt, at least 2 px in front
    of the object (:data:`SUPPORT_FOOT_PX`): a height read too high in front of a face the
    camera sees, whose column runs up the labelled face for most of its length (belt beside
    a tall box's ends read at the face's height, a face's foot rounded up by the matcher).
    Overhangs facing the nadir (a part held up by nothing the camera sees under it) count
    as floating too; pixels of the segment outside the grid or the view count as seen
    object (unknown), so an object cut by the view keeps its points.

    Args:
        pixels_rc: ``(n, 2)`` int rows and columns of the points' pixels.
        height_mm: ``(n,)`` their heights.
        labels: ``(H, W)`` int instance labels, 0 = belt (any object's label holds a
            column up: its own, or another one's before it).
        nadir_px: ``(u, v)`` of the pixel below the camera centre (may lie off the grid).
        belt_distance_mm: camera centre to belt plane, mm.
        in_view: ``(H, W)`` bool, the pixels the camera sees (default: all).

    Returns:
        ``(n,)`` bool, True where the point floats.
    """
    rc = np.asarray(pixels_rc, dtype=np.float64).reshape(-1, 2)
    h = np.clip(np.nan_to_num(np.asarray(height_mm, np.float64), nan=0.0), 0.0, None)
    lab = np.asarray(labels)
    rows, cols = lab.shape
    nu, nv = float(nadir_px[0]), float(nadir_px[1])
    share = h / float(belt_distance_mm)  # of the way from P to the nadir
    du, dv = (nu - rc[:, 1]) * share, (nv - rc[:, 0]) * share  # P -> G, px
    long = np.hypot(du, dv) >= SUPPORT_MIN_PX
    out = np.zeros(rc.shape[0], bool)
    if not long.any():
        return out
    t = np.arange(1, SUPPORT_SAMPLES + 1, dtype=np.float64) / SUPPORT_SAMPLES
    v = np.rint(rc[long, 0, None] + dv[long, None] * t).astype(np.int64)
    u = np.rint(rc[long, 1, None] + du[long, None] * t).astype(np.int64)
    inside = (v >= 0) & (v < rows) & (u >= 0) & (u < cols)
    vi, ui = np.clip(v, 0, rows - 1), np.clip(u, 0, cols - 1)
    belt = inside & (lab[vi, ui] == 0)
    if in_view is not None:
        belt &= np.asarray(in_view, bool)[vi, ui]
    out[long] = (belt.mean(axis=1) > 1.0 - SUPPORT_SHARE) | _foot_on_belt(
        rc[long], du[long], dv[long], lab, in_view)
    return out


def _foot_on_belt(rc: np.ndarray, du: np.ndarray, dv: np.ndarray, lab: np.ndarray,
                  in_view: np.ndarray | None) -> np.ndarray:
    """Whether each point's column, :data:`SUPPORT_FOOT_PX` short of its foot (its pixel
    ``rc`` moved by ``du, dv`` towards the nadir), stands among belt the camera sees: that
    pixel and its eight neighbours are unlabelled and in view (the neighbours keep a point
    on the silhouette, whose column runs along it, from floating by rounding)."""
    length = np.hypot(du, dv)
    share = np.clip(1.0 - SUPPORT_FOOT_PX / np.maximum(length, 1e-9), 0.0, 1.0)
    belt = lab == 0
    if in_view is not None:
        belt &= np.asarray(in_view, bool)
    # off the grid counts as unknown, not belt
    belt = cv2.erode(belt.astype(np.uint8), np.ones((3, 3), np.uint8),
                     borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    rows, cols = lab.shape
    v = np.rint(rc[:, 0] + dv * share).astype(np.int64)
    u = np.rint(rc[:, 1] + du * share).astype(np.int64)
    inside = (v >= 0) & (v < rows) & (u >= 0) & (u < cols)
    return (length > SUPPORT_FOOT_PX) & inside & belt[np.clip(v, 0, rows - 1),
                                                       np.clip(u, 0, cols - 1)]


def _at_height_limit(top_mm: float, height_limit_mm: float | None,
                     bits: np.ndarray | None) -> bool:
    """Whether an object may be taller than the heights searched: its top reads within
    :data:`HEIGHT_LIMIT_MARGIN_MM` of the limit, or :data:`OUT_OF_RANGE_SHARE` of its
    pixels' validity ``bits`` are ``OUT_OF_RANGE``."""
    if height_limit_mm is not None and top_mm >= height_limit_mm - HEIGHT_LIMIT_MARGIN_MM:
        return True
    return bits is not None and bool(np.mean((bits & OUT_OF_RANGE) != 0) >= OUT_OF_RANGE_SHARE)


def _checked_inputs(height_mm: np.ndarray, labels: np.ndarray, xyz_belt_mm: np.ndarray, *,
                    px_per_mm: float, belt_distance_mm: float, height_limit_mm: float | None,
                    validity: np.ndarray | None, baseline_mm: float | None = None,
                    nadir_px: tuple[float, float] | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`measure_objects`' arrays, checked (``InputError`` naming the problem)."""
    height_mm = np.asarray(height_mm)  # float64 box by box (below)
    if height_mm.ndim != 2 or height_mm.shape != np.shape(labels):
        raise InputError(f"height {height_mm.shape} and labels {np.shape(labels)} differ")
    if np.shape(xyz_belt_mm) != (*height_mm.shape, 3):
        raise InputError(f"xyz_belt_mm has shape {np.shape(xyz_belt_mm)}, expected "
                         f"{(*height_mm.shape, 3)}")
    if not (math.isfinite(px_per_mm) and px_per_mm > 0):
        raise InputError(f"px_per_mm must be > 0, got {px_per_mm}")
    if not (math.isfinite(belt_distance_mm) and belt_distance_mm > 0):
        raise InputError(f"belt_distance_mm must be > 0, got {belt_distance_mm}")
    if height_limit_mm is not None and not math.isfinite(height_limit_mm):
        raise InputError(f"height_limit_mm must be finite, got {height_limit_mm}")
    if baseline_mm is not None and not (math.isfinite(baseline_mm) and baseline_mm > 0):
        raise InputError(f"baseline_mm must be > 0, got {baseline_mm}")
    if nadir_px is not None and not (np.shape(nadir_px) == (2,)
                                     and np.isfinite(np.asarray(nadir_px, float)).all()):
        raise InputError(f"nadir_px must be a finite (u, v), got {nadir_px}")
    if validity is not None and np.shape(validity) != height_mm.shape:
        raise InputError(f"validity has shape {np.shape(validity)}, expected {height_mm.shape}")
    labels = np.asarray(labels)
    if not np.issubdtype(labels.dtype, np.integer) or (labels.size and labels.min() < 0):
        raise InputError(f"labels must be non-negative integers, got {labels.dtype}")
    return height_mm, labels


@dataclass(frozen=True)
class EdgeReach:
    """How far the far side of an occluding edge reaches (:func:`below_an_occluding_edge`):
    the aligned scale, the camera's distance to the belt and the pair's baseline (None:
    unknown, :data:`EDGE_REACH_PX` only)."""

    px_per_mm: float
    belt_distance_mm: float
    baseline_mm: float | None = None

    def band_px(self, height_mm: float) -> int:
        """The reach beside a top at ``height_mm``: its parallax above the belt (the width
        of the belt it hides in the earlier frame), px, and :data:`OCCLUSION_FATTENING_PX`;
        0 without a baseline."""
        if self.baseline_mm is None or height_mm <= 0:
            return 0
        z = self.belt_distance_mm
        h = min(float(height_mm), 0.95 * z)
        parallax_px = self.baseline_mm * h / (z - h) * self.px_per_mm
        return math.ceil(parallax_px) + OCCLUSION_FATTENING_PX


def below_an_occluding_edge(height_mm: np.ndarray, edge: EdgeReach | None = None
                            ) -> np.ndarray:
    """Pixels on the far side of an occluding edge: more than :data:`EDGE_JUMP_MM` below a
    pixel of the object within :data:`EDGE_REACH_PX`, or (given ``edge`` with a baseline)
    within ``R = edge.band_px(L)`` of a pixel at a level ``L`` or above (every
    :data:`OCCLUSION_LEVEL_STEP_MM`) and further below ``L`` than a
    :data:`STEEP_FACE_SLOPE` face drops over ``R``.

    The matcher fattens a tall object's top a few pixels onto the belt beside it and reads
    the belt there a few mm high (3-60 mm beside a 260 mm cylinder on mixed-grey-sd); the
    belt point such a pixel's height gives lies far outside the object (up to ``Z / (Z - h)``
    of the top's distance from the nadir), and 1 % of them stretched the cylinder's
    minimum-area rectangle from 100 mm to 160 mm. Beside a tall top lies the belt it hid in
    the earlier frame, as wide as the top's parallax: filled with heights between the top's
    and the belt's (3-37 mm beside a 60 x 60 x 200 mm box on lab-sd, 4-19 px from its top),
    it stretched the box to 121-135 x 77-96 mm (64-74 x 61-72 without it). The same reach
    takes the window's ring of fattened belt (3-8 mm, 0-6 px) off a 40 mm cylinder (64-68
    mm across, 54-60 without; true 50); beside a 25 mm box the ring is no steeper than a
    face on lab-sd's grid and stays (168-178 x 75-80 mm, true 150 x 60). A true point of the
    object that low next to its top lies on a wall under that top, inside the outline the
    top's points draw. A face less steep than :data:`STEEP_FACE_SLOPE` loses nothing to the
    wider reach.

    Args:
        height_mm: ``(H, W)`` the object's heights, 0 elsewhere.
        edge: the reach beside tall tops (None: :data:`EDGE_REACH_PX` only).

    Returns:
        ``(H, W)`` bool.
    """
    h = height_mm.astype(np.float32)
    k = 2 * EDGE_REACH_PX + 1
    out = h < cv2.dilate(h, np.ones((k, k), np.uint8)) - EDGE_JUMP_MM
    if edge is None or edge.baseline_mm is None:
        return out
    top = float(h.max())
    for level in np.arange(OCCLUSION_LEVEL_STEP_MM, top + 1e-3, OCCLUSION_LEVEL_STEP_MM):
        reach = edge.band_px(float(level))
        if reach <= EDGE_REACH_PX:
            continue
        drop_mm = STEEP_FACE_SLOPE * reach / edge.px_per_mm
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * reach + 1,) * 2)
        near = cv2.dilate((h >= level).astype(np.uint8), disk).astype(bool)
        out |= near & (h < level - drop_mm)
    return out


def labels_cut_by_view(labels: np.ndarray, in_view: np.ndarray | None = None) -> set[int]:
    """Labels that touch the grid's border or the edge of the camera's field of view.

    The aligned grid can reach past the raw frame (a wide belt, a tilted camera): an object
    entering the view there is cut by the frame's edge, not by the grid's border.

    Args:
        labels: ``(H, W)`` int instance labels, 0 = belt.
        in_view: ``(H, W)`` bool, pixels inside the raw frame (default: all).

    Returns:
        The ids of the cut objects.
    """
    lab = np.asarray(labels)
    edge = [lab[0], lab[-1], lab[:, 0], lab[:, -1]]
    if in_view is not None:
        if np.shape(in_view) != lab.shape:
            raise InputError(f"in_view has shape {np.shape(in_view)}, expected {lab.shape}")
        outside = ~np.asarray(in_view, bool)
        if outside.any():
            # pixels next to the unseen region (8-neighbourhood)
            near = cv2.dilate(outside.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
            edge.append(lab[near & ~outside])
    return {int(v) for v in np.unique(np.concatenate([e.ravel() for e in edge])) if v > 0}
