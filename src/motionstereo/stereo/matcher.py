"""``DenseMatcher``: cost -> aggregation -> SGM -> WTA -> left-right check -> refinement.

Each stage is a plain function of its own module, and each step of a match one function of
:mod:`.steps`; this module only composes them according to a frozen :class:`MatcherConfig`,
and keeps a small LRU cache of per-image features so that in a
video (frame ``i`` is the right image of one pair and the left image of the next) each frame's
features are computed once.
"""

from __future__ import annotations

import dataclasses
import importlib
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo import steps
from motionstereo.stereo._checks import check_pair, check_range
from motionstereo.stereo.cost import make_cost
from motionstereo.stereo.refine import SUBPIXEL_MODES, SUBPIXEL_SOURCES
from motionstereo.stereo.result import DisparityResult

#: SGM penalty rules (:attr:`MatcherConfig.sgm_rule`)
SGM_RULES = ("hirschmuller", "zbontar")


@dataclass(frozen=True)
class MatcherConfig:
    """Configuration of every stage of the dense matcher.

    Attributes:
        cost: registered matching-cost name (``"census"``, ``"adcensus"``, ``"mccnn"``...).
        cost_params: keyword parameters of the cost factory (e.g. ``{"window": (9, 7)}``).
        aggregation: cross-based aggregation on/off.
        agg_iterations, agg_l1, agg_l2, agg_tau1, agg_tau2: its parameters (Mei et al.).
        sgm_paths: 0 (no SGM), 4 or 8.
        P1, P2: SGM penalties, in cost units.
        p2_gamma: P2 adaptation, intensity levels (``P2 * gamma / |dI|`` above it; 0 = off).
        sgm_rule: ``"hirschmuller"`` (the ``p2_gamma`` rule on the left image) or
            ``"zbontar"`` (:func:`.zbontar.sgm_zbontar`: penalties divided by ``sgm_q1`` or
            ``sgm_q2`` where one or both images step by ``sgm_tau`` or more, ``P1`` divided by
            ``sgm_v`` on vertical paths; steps measured on the cost's ``guide_image``, else on
            the grey image normalised to zero mean and unit standard deviation).
        sgm_tau, sgm_q1, sgm_q2, sgm_v: parameters of the ``"zbontar"`` rule.
        agg_after_iterations: cross-based aggregation passes of the SGM output, before the
            winner is taken (Zbontar's ``cbca_i2``; 0 = off; arms as for ``aggregation``).
        uniqueness: uniqueness ratio (0.1 = 10 %; 0 = off).
        lr_check: left-right consistency check on/off.
        lr_tolerance: accepted left-right difference, pixels.
        subpixel: ``"parabola"``, ``"equiangular"`` or ``"none"`` (fit to the cost curve).
        subpixel_source: the costs ``subpixel`` is fitted to: ``"sgm"`` (the regularised
            ones, where the winner is taken; they read towards whole pixels) or ``"cost"``
            (the matching cost, after the cross-based aggregation when that is on, summed over
            a box of radius ``subpixel_radius`` at SGM's winner:
            :func:`.refine.box_subpixel_refine`).
        subpixel_radius: that box's radius, pixels.
        subpixel_min_slope: where the box's cost rises by less than this from the winner to
            its higher neighbour (cost units per box pixel: census bits), the ``"sgm"`` fit
            is kept (a surface of little texture: the matching cost is flat, its fit noise).
        gradient_iterations: Gauss-Newton intensity refinement of the sub-pixel disparity of
            reliable pixels (:func:`.refine.gradient_subpixel`), 0 = off.
        gradient_radius: its window radius, pixels.
        fill: fill mismatches (16-direction median) and occlusions (background side).
        median: median window (0 = off, 3 or 5).
        bilateral: joint bilateral filter (guided by the left image) on/off.
        bilateral_radius, bilateral_sigma_space, bilateral_sigma_colour,
        bilateral_sigma_disparity: its parameters (pixels, pixels, levels, pixels).
        blur_sigma: last step, :func:`.zbontar.threshold_blur` (Gaussian mean over neighbours
            within ``blur_threshold`` pixels of disparity), spatial sigma in pixels; 0 = off.
        blur_threshold: its disparity threshold, pixels.
        feature_cache: how many images' features the matcher keeps (LRU, keyed matches only).
        border_cost: cost written where the right pixel is outside the image, as a fraction of
            the cost's ``invalid_cost`` (None = keep it); a neutral value lets SGM carry the
            disparity of the image interior into the left border band (0.3 lowers dense
            bad-2.0 on the shared Middlebury scenes by about a fifth for census and MC-CNN).
    """

    cost: str = "census"
    cost_params: Mapping[str, Any] = field(default_factory=dict)
    aggregation: bool = False
    agg_iterations: int = 2
    agg_l1: int = 34
    agg_l2: int = 17
    agg_tau1: int = 20
    agg_tau2: int = 6
    sgm_paths: int = 8
    P1: float = 10.0
    P2: float = 120.0
    p2_gamma: float = 0.0
    sgm_rule: str = "hirschmuller"
    sgm_tau: float = 0.08
    sgm_q1: float = 4.0
    sgm_q2: float = 8.0
    sgm_v: float = 1.5
    agg_after_iterations: int = 0
    uniqueness: float = 0.0
    lr_check: bool = True
    lr_tolerance: float = 1.0
    subpixel: str = "equiangular"
    subpixel_source: str = "sgm"
    subpixel_radius: int = 2
    subpixel_min_slope: float = 0.0
    gradient_iterations: int = 0
    gradient_radius: int = 2
    fill: bool = True
    median: int = 5
    bilateral: bool = False
    bilateral_radius: int = 3
    bilateral_sigma_space: float = 2.0
    bilateral_sigma_colour: float = 10.0
    bilateral_sigma_disparity: float = 1.0
    blur_sigma: float = 0.0
    blur_threshold: float = 2.0
    feature_cache: int = 4
    border_cost: float | None = 0.3

    def __post_init__(self) -> None:
        if self.sgm_paths not in (0, 4, 8):
            raise InputError(f"sgm_paths must be 0, 4 or 8, got {self.sgm_paths}")
        if self.subpixel not in SUBPIXEL_MODES:
            raise InputError(f"subpixel must be one of {SUBPIXEL_MODES}, got {self.subpixel!r}")
        if self.subpixel_source not in SUBPIXEL_SOURCES or self.subpixel_radius < 0:
            raise InputError(
                f"subpixel_source must be one of {SUBPIXEL_SOURCES} and subpixel_radius >= 0, "
                f"got {self.subpixel_source!r}, {self.subpixel_radius}"
            )
        if self.median not in (0, 1, 3, 5, 7):
            raise InputError(f"median must be 0, 3, 5 or 7, got {self.median}")
        if self.sgm_rule not in SGM_RULES:
            raise InputError(f"sgm_rule must be one of {SGM_RULES}, got {self.sgm_rule!r}")
        if self.agg_after_iterations < 0:
            raise InputError(f"agg_after_iterations must be >= 0, got {self.agg_after_iterations}")
        if self.blur_sigma < 0:
            raise InputError(f"blur_sigma must be >= 0, got {self.blur_sigma}")
        if self.agg_iterations < 1:
            raise InputError(f"agg_iterations must be >= 1, got {self.agg_iterations}")
        if self.feature_cache < 0:
            raise InputError(f"feature_cache must be >= 0, got {self.feature_cache}")

    def replace(self, **changes: Any) -> MatcherConfig:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, for writing next to outputs."""
        d = dataclasses.asdict(self)
        d["cost_params"] = {
            k: list(v) if isinstance(v, tuple) else v for k, v in dict(self.cost_params).items()
        }
        return d


PresetSource = MatcherConfig | Callable[[], MatcherConfig] | str
PRESETS: dict[str, PresetSource] = {}


def register_preset(name: str, config: PresetSource) -> None:
    """Register a named configuration.

    Args:
        name: preset name, e.g. ``"default"``.
        config: a :class:`MatcherConfig`, a callable returning one, or a lazy
            ``"module:attribute"`` string naming either (imported on first use, so presets of
            optional costs cost nothing until asked for).
    """
    PRESETS[name] = config


def available_presets() -> list[str]:
    """Names of the registered presets (lazy ones included, even if they cannot load)."""
    return sorted(PRESETS)


def preset_available(name: str) -> bool:
    """Whether ``name`` resolves to a configuration (imports lazy presets)."""
    try:
        get_preset(name)
    except InputError:
        return False
    return True


def get_preset(name: str) -> MatcherConfig:
    """The configuration registered as ``name``.

    Raises:
        InputError: unknown name, or a lazy preset whose module cannot be imported.
    """
    try:
        source = PRESETS[name]
    except KeyError:
        raise InputError(
            f"unknown matcher preset {name!r}; available: {', '.join(available_presets())}"
        ) from None
    if isinstance(source, str):
        module_name, _, attr = source.partition(":")
        try:
            source = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise InputError(
                f"matcher preset {name!r} is not available in this installation ({source}: {exc})"
            ) from None
    if callable(source) and not isinstance(source, MatcherConfig):
        try:
            source = source()
        except ImportError as exc:
            raise InputError(f"matcher preset {name!r} is not available: {exc}") from None
    if not isinstance(source, MatcherConfig):
        raise InputError(f"matcher preset {name!r} did not give a MatcherConfig")
    return source


class DenseMatcher:
    """Dense stereo matcher for rectified pairs.

    Args:
        config: a :class:`MatcherConfig` or the name of a registered preset.

    Attributes:
        config: the resolved configuration.
        feature_computations: how many times image features were computed (cache misses).
    """

    def __init__(self, config: MatcherConfig | str = "default") -> None:
        self.config = get_preset(config) if isinstance(config, str) else config
        if not isinstance(self.config, MatcherConfig):
            raise InputError(f"config must be a MatcherConfig or preset name, got {config!r}")
        self.cost = make_cost(self.config.cost, **dict(self.config.cost_params))
        self.feature_computations = 0
        self._cache: OrderedDict[Hashable, tuple[tuple[int, ...], Any]] = OrderedDict()
        self._sgm_buffer: np.ndarray | None = None
        self._cost_buffer: np.ndarray | None = None

    def _workspace(self, shape: tuple[int, ...]) -> np.ndarray:
        """The uint16 SGM sum buffer for volumes of ``shape``, reused from call to call (a
        fresh one costs a page fault per 4 KiB at every pair)."""
        if self._sgm_buffer is None or self._sgm_buffer.shape != shape:
            self._sgm_buffer = np.empty(shape, dtype=np.uint16)
        return self._sgm_buffer

    def clear_cache(self) -> None:
        """Forget the cached features."""
        self._cache.clear()

    def features(self, image: np.ndarray, key: Hashable | None = None) -> Any:
        """Features of ``image``, from the cache when ``key`` was seen with an image this shape."""
        if key is not None and key in self._cache:
            shape, feats = self._cache[key]
            if shape == image.shape:
                self._cache.move_to_end(key)
                return feats
        feats = self.cost.features(image)
        self.feature_computations += 1
        if key is not None and self.config.feature_cache > 0:
            self._cache[key] = (image.shape, feats)
            self._cache.move_to_end(key)
            while len(self._cache) > self.config.feature_cache:
                self._cache.popitem(last=False)
        return feats

    def _volume_buffer(self, shape: tuple[int, ...]) -> np.ndarray | None:
        """The cost volume buffer for costs with an ``out_dtype`` (None for the others): the
        volume is consumed within one call, so one buffer serves every pair."""
        out_dtype = getattr(self.cost, "out_dtype", None)
        if out_dtype is None:
            return None
        buffer = self._cost_buffer
        if buffer is None or buffer.shape != shape or buffer.dtype != out_dtype:
            self._cost_buffer = buffer = np.empty(shape, dtype=out_dtype)
        return buffer

    def match(
        self,
        left: np.ndarray,
        right: np.ndarray,
        *,
        min_disparity: int,
        num_disparities: int,
        left_key: Hashable | None = None,
        right_key: Hashable | None = None,
    ) -> DisparityResult:
        """Disparity of the left image of a rectified pair.

        The steps of :mod:`.steps`, in order: features, cost volume, aggregation, SGM
        (:func:`.steps.regularise`, fused with the winners when nothing sits between them),
        winners (their sub-pixel part from the matching cost when ``subpixel_source`` is
        ``"cost"``) and their flags, left-right validation, refinement and filters, confidence;
        the seconds each took are ``timings_s`` of the result.

        Args:
            left, right: ``(H, W)`` or ``(H, W, 3)`` uint8 images of the same size (BGR).
            min_disparity: smallest disparity searched, pixels (may be negative).
            num_disparities: number of integer disparities, ``>= 1``; range
                ``[min, min + num)``.
            left_key, right_key: optional hashable ids of the images (e.g. frame indices):
                features of a key already seen are reused instead of recomputed.

        Returns:
            :class:`DisparityResult` for the left image.
        """
        left, right = check_pair(left, right)
        min_d, num_d = check_range(min_disparity, num_disparities)
        cfg = self.config
        clock = _Laps()
        lf = self.features(left, left_key)
        rf = self.features(right, right_key)
        clock.lap("features")
        hw = left.shape[:2]
        vol = steps.cost_volume(
            self.cost, lf, rf, min_d, num_d, hw, cfg, out=self._volume_buffer((*hw, num_d))
        )
        clock.lap("cost")
        if cfg.aggregation:
            vol = steps.aggregate(vol, left, cfg, cfg.agg_iterations)
        matching = vol
        clock.lap("aggregate")
        vol, wta = steps.regularise(
            vol,
            left,
            right,
            min_d,
            cfg,
            guide=getattr(self.cost, "guide_image", None),
            workspace=self._workspace,
        )
        clock.lap("sgm")
        if wta is None:
            wta = steps.winners(vol, min_d, cfg)
        wta = steps.subpixel_from_cost(wta, matching, min_d, cfg)
        flags = steps.range_flags(wta, min_d, num_d)
        clock.lap("wta")
        validity = steps.validate(flags, wta, min_d, num_d, cfg)
        clock.lap("validate")
        out = steps.refine_disparity(wta.disparity_px, validity, left, right, cfg)
        out = steps.filter_disparity(out, left, cfg)
        conf = steps.confidence_map(wta.margin, out, validity.flags)
        clock.lap("refine")
        return DisparityResult(out, conf, validity.flags, min_d, num_d, clock.seconds)


class _Laps:
    """Seconds between successive :meth:`lap` calls, by name (``perf_counter``)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.seconds[name] = now - self._last
        self._last = now


# ---------------------------------------------------------------------------- presets
register_preset(
    "default",
    MatcherConfig(
        cost="census",
        cost_params={"window": (7, 5)},
        sgm_paths=4,
        P1=12.0,
        P2=80.0,
        p2_gamma=0.0,
        border_cost=0.3,
        subpixel="equiangular",
        median=5,
    ),
)
register_preset(
    "accurate",
    MatcherConfig(
        cost="census",
        cost_params={"window": (9, 7)},
        sgm_paths=8,
        P1=20.0,
        P2=250.0,
        p2_gamma=10.0,
        border_cost=0.3,
        subpixel="equiangular",
        median=5,
        bilateral=True,
    ),
)
#: motion stereo (the pipeline's): small disparity ranges at video rate; the sub-pixel value
#: comes from the equiangular fit to the SGM costs, which reads up to 0.19 px towards whole
#: pixels (add ``gradient_iterations``, or use ``motion-precise`` or ``motion-unlocked``)
register_preset(
    "motion",
    MatcherConfig(
        cost="census",
        cost_params={"window": (7, 5)},
        sgm_paths=4,
        P1=12.0,
        P2=80.0,
        border_cost=0.3,
        subpixel="equiangular",
        median=3,
    ),
)
#: ``motion`` with the sub-pixel fit to the census cost summed over a 7x7 box at SGM's winner
#: (``subpixel_source="cost"``: within 0.03 px on a belt texture), except where that cost
#: rises by less than 2.5 bits per pixel of shift (little texture: the `sea` fish at
#: 1.2-2.1, belt textures 5-8), where the fit to the SGM costs stays; the pipeline matches a
#: plain, painted belt's pairs with ``motion`` instead (``monocular.PLAIN_BELT_PRESETS``). Not
#: the pipeline's default: lab-sd's fused pyramid covers less of its CAD with it (0.87 against
#: 0.89) and mixed-grey-sd loses 0.06 % more pixels (docs/results.md, 2026-12-21, thin tails)
register_preset(
    "motion-unlocked",
    lambda: get_preset("motion").replace(
        subpixel_source="cost", subpixel_radius=3, subpixel_min_slope=2.5
    ),
)
register_preset(
    "motion-precise",
    MatcherConfig(
        cost="census",
        cost_params={"window": (7, 5)},
        sgm_paths=4,
        P1=12.0,
        P2=80.0,
        border_cost=0.3,
        subpixel="equiangular",
        gradient_iterations=2,
        gradient_radius=2,
        median=3,
    ),
)
register_preset("mccnn-fast", "motionstereo.stereo.cost.mccnn:preset_fast")
register_preset("mccnn-accurate", "motionstereo.stereo.cost.mccnn:preset_accurate")
