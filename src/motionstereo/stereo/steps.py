"""The steps of :meth:`.matcher.DenseMatcher.match`, one function each (as Pandora's).

1. :func:`cost_volume`: the matching cost of every pixel and disparity, with the border
   cost; :func:`aggregate` the optional cross-based aggregation (Mei et al.).
2. :func:`regularise`: semi-global matching. :func:`sgm_route` is the one place where the SGM
   route is chosen: ``"fused"`` (Hirschmüller's rule and nothing between SGM and the winners:
   :func:`.sgm.sgm_wta` takes the winners inside the last sweep), ``"separate"`` (SGM, then the
   after-SGM aggregation, then the winners), ``"zbontar"`` (:func:`.zbontar.sgm_zbontar`) or
   ``"none"``.
3. :func:`winners` (winner-takes-all, unless the fused route took them),
   :func:`subpixel_from_cost` (their sub-pixel part refitted to the matching cost),
   :func:`range_flags`
   (ambiguous, out-of-range and border bits) and :func:`validate` (left-right check: mismatch,
   occlusion, the reliable pixels).
4. :func:`refine_disparity` (Gauss-Newton sub-pixel refinement, filling),
   :func:`filter_disparity` (median, bilateral, threshold blur) and :func:`confidence_map`.

Each step takes the arrays of the step before and the :class:`.matcher.MatcherConfig`, so a step
can be replaced or tested on its own; results are those of the single function they came from.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo import result as vbits
from motionstereo.stereo.aggregate import cross_aggregate
from motionstereo.stereo.disparity import WTAResult, winner_takes_all
from motionstereo.stereo.refine import (
    bilateral_filter,
    box_subpixel_refine,
    fill_invalid,
    gradient_subpixel,
    median_filter,
)
from motionstereo.stereo.sgm import sgm, sgm_wta
from motionstereo.stereo.validate import left_right_check
from motionstereo.stereo.zbontar import normalized_guide, sgm_zbontar, threshold_blur

if TYPE_CHECKING:
    from motionstereo.stereo.matcher import MatcherConfig

#: the routes of :func:`sgm_route`
SGM_ROUTES = ("none", "fused", "separate", "zbontar")


@dataclass(frozen=True)
class Validity:
    """Validity of the winners of one pair.

    Attributes:
        flags: ``(H, W)`` uint16 bits of :mod:`.result` (filled in by the later steps too).
        mismatch: ``(H, W)`` bool, failed the left-right check, or ambiguous and not occluded.
        occluded: ``(H, W)`` bool, occluded in the right image.
        reliable: ``(H, W)`` bool, neither.
    """

    flags: np.ndarray
    mismatch: np.ndarray
    occluded: np.ndarray
    reliable: np.ndarray


# ---------------------------------------------------------------------------- 1. cost volume
def cost_volume(
    cost: Any,
    left_features: Any,
    right_features: Any,
    min_d: int,
    num_d: int,
    shape_hw: tuple[int, int],
    cfg: MatcherConfig,
    *,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """The ``(H, W, num_d)`` cost volume of a pair, with ``cfg.border_cost`` written where the
    right pixel is outside the image.

    Args:
        cost: the matching cost (:func:`.cost.make_cost`).
        left_features, right_features: its features of the two images.
        min_d, num_d: disparity range.
        shape_hw: image size ``(H, W)``.
        cfg: matcher configuration.
        out: buffer for costs with an ``out_dtype`` (None: the cost allocates).

    Raises:
        InputError: the cost gave a volume of another shape.
    """
    if out is not None:
        vol = cost.volume(left_features, right_features, min_d, num_d, out=out)
    else:
        vol = cost.volume(left_features, right_features, min_d, num_d)
    if vol.shape != (*shape_hw, num_d):
        raise InputError(
            f"cost {cfg.cost!r} returned a volume of shape {vol.shape}, expected "
            f"{(*shape_hw, num_d)}"
        )
    if cfg.border_cost is not None:
        vol = set_border_cost(vol, min_d, cfg.border_cost * float(cost.invalid_cost))
    return vol


def set_border_cost(vol: np.ndarray, min_d: int, value: float) -> np.ndarray:
    """Write ``value`` where the right pixel ``x - (min_d + k)`` is outside the image."""
    W, D = vol.shape[1], vol.shape[2]
    if not vol.flags.writeable:
        vol = vol.copy()
    if np.issubdtype(vol.dtype, np.integer):
        value = float(np.clip(round(value), np.iinfo(vol.dtype).min, np.iinfo(vol.dtype).max))
    for k in range(D):  # one slice per disparity, not per pixel
        d = min_d + k
        if d > 0:
            vol[:, : min(d, W), k] = value
        elif d < 0:
            vol[:, max(W + d, 0) :, k] = value
    return vol


def aggregate(vol: np.ndarray, left: np.ndarray, cfg: MatcherConfig, iterations: int) -> np.ndarray:
    """Cross-based aggregation of ``vol`` on the arms of ``left`` (``cfg.agg_*``)."""
    return cross_aggregate(
        vol,
        left,
        iterations=iterations,
        L1=cfg.agg_l1,
        L2=cfg.agg_l2,
        tau1=cfg.agg_tau1,
        tau2=cfg.agg_tau2,
    )


# ---------------------------------------------------------------------------- 2. regularisation
def sgm_route(cfg: MatcherConfig) -> str:
    """The SGM route of a configuration, one of :data:`SGM_ROUTES` (the only place it is
    chosen): fused SGM + winners unless a step sits between them (the Zbontar rule or the
    after-SGM aggregation)."""
    if not cfg.sgm_paths:
        return "none"
    if cfg.sgm_rule == "zbontar":
        return "zbontar"
    if cfg.agg_after_iterations > 0:
        return "separate"
    return "fused"


def regularise(
    vol: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    min_d: int,
    cfg: MatcherConfig,
    *,
    guide: Callable[[np.ndarray], np.ndarray] | None = None,
    workspace: Callable[[tuple[int, ...]], np.ndarray] | None = None,
) -> tuple[np.ndarray | None, WTAResult | None]:
    """Semi-global matching of the cost volume, by the route of :func:`sgm_route`.

    Args:
        vol: ``(H, W, D)`` cost volume.
        left, right: the images (the right one for the Zbontar rule only).
        min_d: disparity of index 0.
        cfg: matcher configuration.
        guide: image normalisation of the Zbontar rule (the cost's ``guide_image``; default
            :func:`.zbontar.normalized_guide`).
        workspace: gives the uint16 buffer of the fused integer kernels for a volume shape.

    Returns:
        ``(volume, None)`` for the winners to be taken from the regularised volume, or
        ``(None, wta)`` when the fused route took them already.
    """
    route = sgm_route(cfg)
    if route == "fused":
        _, wta = sgm_wta(
            vol,
            left,
            min_d,
            paths=cfg.sgm_paths,
            P1=cfg.P1,
            P2=cfg.P2,
            gamma=cfg.p2_gamma,
            uniqueness=cfg.uniqueness,
            subpixel=cfg.subpixel,
            with_right=cfg.lr_check,
            keep_volume=False,
            workspace=None if workspace is None else workspace(vol.shape),
        )
        return None, wta
    if route == "zbontar":
        g = guide or normalized_guide
        vol = sgm_zbontar(
            vol,
            g(left),
            g(right),
            min_d,
            paths=cfg.sgm_paths,
            P1=cfg.P1,
            P2=cfg.P2,
            tau=cfg.sgm_tau,
            Q1=cfg.sgm_q1,
            Q2=cfg.sgm_q2,
            V=cfg.sgm_v,
        )
    elif route == "separate":
        vol = sgm(vol, left, paths=cfg.sgm_paths, P1=cfg.P1, P2=cfg.P2, gamma=cfg.p2_gamma)
    if route != "none" and cfg.agg_after_iterations > 0:
        vol = aggregate(vol, left, cfg, cfg.agg_after_iterations)
    return vol, None


# ------------------------------------------------------------------------ 3. disparity, validity
def winners(vol: np.ndarray, min_d: int, cfg: MatcherConfig) -> WTAResult:
    """Winner-takes-all disparity (and the right image's, for the left-right check)."""
    return winner_takes_all(
        vol, min_d, uniqueness=cfg.uniqueness, subpixel=cfg.subpixel, with_right=cfg.lr_check
    )


def subpixel_from_cost(
    wta: WTAResult, matching: np.ndarray, min_d: int, cfg: MatcherConfig
) -> WTAResult:
    """The winners with their sub-pixel part fitted to the matching cost ``matching`` (the
    volume SGM was given) summed over a box (:func:`.refine.box_subpixel_refine`) when
    ``cfg.subpixel_source`` is ``"cost"``, except where that cost is flatter than
    ``cfg.subpixel_min_slope``; else ``wta`` unchanged."""
    if cfg.subpixel_source != "cost" or cfg.subpixel == "none":
        return wta
    offset = box_subpixel_refine(
        matching,
        wta.index,
        radius=cfg.subpixel_radius,
        mode=cfg.subpixel,
        min_slope=cfg.subpixel_min_slope,
    )
    disp = (wta.index + np.float32(min_d)).astype(np.float32) + offset
    flat = np.isnan(offset)  # too little texture: the SGM fit stays
    disp[flat] = wta.disparity_px[flat]
    return dataclasses.replace(wta, disparity_px=disp)


def range_flags(wta: WTAResult, min_d: int, num_d: int) -> np.ndarray:
    """``(H, W)`` uint16 flags of the winners: ambiguous (failed the uniqueness test), out of
    range (the winner is the first or last disparity) and border (part of the range leaves the
    right image)."""
    disp = wta.disparity_px
    flags = np.zeros(disp.shape, dtype=np.uint16)
    flags[~wta.unique] |= vbits.AMBIGUOUS
    if num_d > 1:
        edge = (wta.index == 0) | (wta.index == num_d - 1)
        flags[edge] |= vbits.OUT_OF_RANGE
    W = disp.shape[1]
    border_cols = np.arange(W) - (min_d + num_d - 1) < 0
    border_cols |= np.arange(W) - min_d >= W
    flags[:, border_cols] |= vbits.BORDER
    return flags


def validate(
    flags: np.ndarray, wta: WTAResult, min_d: int, num_d: int, cfg: MatcherConfig
) -> Validity:
    """Left-right check (when ``cfg.lr_check``) added to ``flags`` (in place), and the
    mismatched, occluded and reliable pixels; an ambiguous pixel not occluded is a mismatch."""
    if cfg.lr_check:
        flags |= left_right_check(
            wta.disparity_px,
            wta.right_disparity_px,
            min_disparity=min_d,
            num_disparities=num_d,
            tolerance=cfg.lr_tolerance,
        )
    ambiguous = (flags & vbits.AMBIGUOUS) != 0
    mismatch = ((flags & vbits.MISMATCH) != 0) | (ambiguous & ((flags & vbits.OCCLUDED) == 0))
    occluded = (flags & vbits.OCCLUDED) != 0
    flags[mismatch] |= vbits.MISMATCH
    return Validity(flags, mismatch, occluded, ~(mismatch | occluded))


# ---------------------------------------------------------------------------- 4. post-processing
def refine_disparity(
    disp: np.ndarray,
    validity: Validity,
    left: np.ndarray,
    right: np.ndarray,
    cfg: MatcherConfig,
) -> np.ndarray:
    """Gauss-Newton sub-pixel refinement of the reliable pixels (``cfg.gradient_*``), then the
    others filled (``cfg.fill``: FILLED added to ``validity.flags``) or NaN; float32."""
    reliable = validity.reliable
    if cfg.gradient_iterations > 0:
        refined = gradient_subpixel(
            np.where(reliable, disp, np.float32(np.nan)),
            left,
            right,
            radius=cfg.gradient_radius,
            iterations=cfg.gradient_iterations,
        )
        disp = np.where(reliable, refined, disp).astype(np.float32)
    if not cfg.fill:
        return np.where(reliable, disp, np.float32(np.nan)).astype(np.float32)
    filled = fill_invalid(disp, reliable, mismatch=validity.mismatch, occluded=validity.occluded)
    validity.flags[~reliable & np.isfinite(filled)] |= vbits.FILLED
    return np.where(reliable, disp, filled).astype(np.float32)


def filter_disparity(out: np.ndarray, left: np.ndarray, cfg: MatcherConfig) -> np.ndarray:
    """Median (``cfg.median``), joint bilateral (``cfg.bilateral_*``) and threshold blur
    (``cfg.blur_*``) filters, in this order."""
    if cfg.median > 1:
        out = median_filter(out, size=cfg.median)
    if cfg.bilateral:
        out = bilateral_filter(
            out,
            left,
            radius=cfg.bilateral_radius,
            sigma_space=cfg.bilateral_sigma_space,
            sigma_colour=cfg.bilateral_sigma_colour,
            sigma_disparity=cfg.bilateral_sigma_disparity,
        )
    if cfg.blur_sigma > 0:
        out = threshold_blur(out, sigma=cfg.blur_sigma, threshold=cfg.blur_threshold)
    return out


def confidence_map(margin: np.ndarray, out: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """Confidence (0..1) of the final disparity ``out``: 5 x the winner's margin, 0.1 where
    filled, 0 where there is none; adds VALID to ``flags`` (in place) where ``out`` is finite."""
    finite = np.isfinite(out)
    flags[finite] |= vbits.VALID
    conf = np.clip(margin * np.float32(5.0), 0.0, 1.0).astype(np.float32)
    conf[(flags & vbits.FILLED) != 0] = np.float32(0.1)
    conf[~finite] = 0.0
    return conf
