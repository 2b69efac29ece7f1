"""The run writer: one measure-and-write step for the monocular and the binocular runs.

A run hands each pair's arrays and object labels to a :class:`RunWriter`; the writer
measures the objects (:func:`~motionstereo.reconstruct.measure.measure_objects`, on the
labels' cores at their colour edges: :mod:`motionstereo.segment.colour_edges`), writes
the products asked for (:class:`~motionstereo.pipeline.products.ProductWriter`), in a
background thread when the run has more than one worker, and at the end writes
``pairs.csv``, ``objects.csv`` and ``summary.json`` (listing the products written).
``grid.npz`` and the resume records (``pairs/<pair>.json``) are the product writer's.

Which per-pair products a run writes is ``products`` (``--products``): a subset of
:data:`~motionstereo.io.product_list.PRODUCTS`, all by default. A product left out is not
written (nor kept from an earlier run), and a later stage that needs it says so naming the
product and the flag (:func:`~motionstereo.io.product_list.require_products`; the list and
its readers are in :mod:`motionstereo.io.product_list`, below every stage that reads a run).

How a run writes them (which products, how hard its PNGs are compressed) is one
:class:`RunOutputs`: options that do not change any result, so ``summary.json`` records them
apart from the pipeline's ``config`` (under ``outputs``) and a run resumes across them.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from motionstereo.io.atomic import write_json_atomic
from motionstereo.pipeline._workers import BackgroundCalls
from motionstereo.pipeline.products import (
    OBJECT_CLOUD_MARGIN_MM,
    ProductWriter,
    check_png_compression,
    png_compression_record,
)
from motionstereo.reconstruct.measure import measure_objects
from motionstereo.segment.colour_edges import edge_blur_px, object_outlines
from motionstereo.stereo.result import unmeasured_parts

_log = logging.getLogger(__name__)


#: what the pairs present were made with (see :func:`same_settings`)
SETTINGS_FILE = "run_settings.json"


def same_settings(out: Path, settings: dict[str, Any], *,
                  upgrade: Callable[[dict[str, Any]], None] | None = None) -> bool:
    """Record a run's settings in ``OUT/run_settings.json``; False when an earlier run there
    used others (its pairs are then redone, with a note).

    Args:
        out: the run folder.
        settings: the run's settings, as they read back from JSON.
        upgrade: brings an older record up to date in place before it is compared (a setting
            added since, with the value those runs had).
    """
    path = out / SETTINGS_FILE
    previous = None
    if path.is_file():
        try:
            previous = json.loads(path.read_text())
        except (OSError, ValueError):
            previous = None
    if upgrade is not None and isinstance(previous, dict):
        upgrade(previous)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, settings, indent=1)  # whole or not at all
    same = previous == settings
    if previous is not None and not same and any((out / "pairs").glob("*.json")):
        old = previous if isinstance(previous, dict) else {}
        changed = sorted(k for k in {*settings, *old} if settings.get(k) != old.get(k))
        _log.info("note: %s holds a run with other settings (%s); redoing every pair", out,
                  ", ".join(changed))
    return same


@dataclass(frozen=True)
class RunOutputs:
    """How a run writes its per-pair products: options that change no result.

    One object, so that an output option added later does not grow the run functions'
    signatures (:func:`~motionstereo.pipeline.run.run_clip`).

    Attributes:
        products: the per-pair products written (``--products``): comma-separated names or
            a sequence of them (kept as a tuple), see
            :func:`~motionstereo.io.product_list.resolve_products`; None: all.
        png_compression: zlib level of the product PNGs (``--png-compression``, 0-9: 0
            stores them uncompressed, fastest and largest; 1 is the fast level, 9 the
            smallest); None: the default, the colour frame at 0 and the maps at 1 (see
            :func:`~motionstereo.pipeline.products.png_params`). The pixels are the same
            at every level.

    Raises:
        InputError: a level that is not an integer 0-9.
    """

    products: str | tuple[str, ...] | None = None
    png_compression: int | None = None

    def __post_init__(self) -> None:
        if self.products is not None and not isinstance(self.products, str):
            object.__setattr__(self, "products", tuple(self.products))
        check_png_compression(self.png_compression)

    def record(self) -> dict[str, Any]:
        """What ``summary.json`` records of them under ``outputs`` (the products are its
        ``products`` list): the level of the files this run wrote (pairs kept from an
        earlier run keep theirs; their pixels are the same)."""
        return {"png_compression": png_compression_record(self.png_compression)}


@dataclass(frozen=True)
class Measuring:
    """How a run measures its objects (:func:`~motionstereo.reconstruct.measure.
    measure_objects`).

    Attributes:
        px_per_mm: output pixels per mm on the belt plane.
        belt_distance_mm: camera centre to belt plane, mm.
        height_limit_mm: the top of the heights searched (objects reaching it are flagged).
        in_view: ``(H, W)`` bool, the output pixels the (left) camera sees.
        nadir_px: the output pixel below the camera centre, on a top-down grid (the points
            floating over belt the camera sees are left out of the objects' length and
            width, :func:`~motionstereo.reconstruct.measure.unsupported_points`); None: not
            tested.
    """

    px_per_mm: float
    belt_distance_mm: float
    height_limit_mm: float
    in_view: np.ndarray
    nadir_px: tuple[float, float] | None = None


@dataclass
class PairProducts:
    """What a run hands the writer for one pair.

    Attributes:
        index: the pair.
        reconstruction: heights, depth and belt-frame xyz (``height_mm``, ``depth_mm``,
            ``xyz_belt_mm``).
        confidence: ``(H, W)`` matcher confidence, 0..1.
        colour_bgr: the left frame on the products' grid.
        validity: ``(H, W)`` matcher validity bits (None: none).
        labels: ``(H, W)`` object ids (0 = belt), as written to ``foreground/``.
        margin_px: the segmenter's safety margin still around the labels (their cores are
            measured, :func:`~motionstereo.segment.base.label_cores`).
        record: the pair's fields of ``pairs/<pair>.json``.
    """

    index: int
    reconstruction: Any
    confidence: np.ndarray
    colour_bgr: np.ndarray
    validity: np.ndarray | None
    labels: np.ndarray
    margin_px: int
    record: dict[str, Any]


class RunWriter:
    """Measures each pair's objects and writes its products, then the run's tables and summary.

    Use as a context manager around the loop over pairs: :meth:`submit` runs the
    measure-and-write step in a thread of its own when ``background`` (the products of a pair
    are written while the next pairs are made; the files do not depend on it), and leaving the
    block waits for every pair.

    Making one removes the folder's ``summary.json`` (and report, evaluation) at once: a run
    stopped from then on does not look finished.

    Args:
        out_dir: the run folder.
        resume: keep the pairs an earlier run completed (see :class:`ProductWriter`).
        products: the per-pair products to write
            (:func:`~motionstereo.io.product_list.resolve_products`).
        clouds: the cloud mode (``"all"``, ``"objects"``, ``"none"``).
        png_compression: the PNGs' zlib level (:class:`RunOutputs`; None: the default).
    """

    def __init__(self, out_dir: str | Path, *, resume: bool, products: Iterable[str],
                 clouds: str, png_compression: int | None = None) -> None:
        self.out = Path(out_dir)
        self.products = tuple(products)
        self.clouds = clouds if "clouds" in self.products else "none"
        self.png_compression = png_compression
        self.files = ProductWriter(out_dir, resume=resume, products=self.products,
                                   png_compression=png_compression)
        self._measuring: Measuring | None = None
        self._calls: BackgroundCalls | None = None

    def writing(self, measuring: Measuring, *, background: bool) -> RunWriter:
        """Set how objects are measured, and whether in a background thread; returns self,
        the context manager of the loop over pairs."""
        self._measuring = measuring
        self._calls = BackgroundCalls(enabled=background)
        return self

    def __enter__(self) -> RunWriter:
        if self._calls is None:
            raise RuntimeError("RunWriter: call writing() before entering")
        self._calls.__enter__()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        assert self._calls is not None
        self._calls.__exit__(exc_type, exc, tb)

    def is_done(self, index: int) -> bool:
        """Whether pair ``index`` is kept from an earlier run (:meth:`ProductWriter.is_done`)."""
        return self.files.is_done(index)

    def call(self, function: Callable[..., Any], *args: Any) -> None:
        """``function(*args)`` in the writer's thread, in order with the pairs submitted
        (e.g. a kept pair's frame shown to a segmenter that learns the belt)."""
        if self._calls is None:
            raise RuntimeError("RunWriter: call() outside a writing() block")
        self._calls.submit(function, *args)

    def submit(self, make: Callable[[], PairProducts]) -> None:
        """Measure and write the pair ``make()`` gives (called in the writer's thread, in
        submission order: ``make`` may hold state that goes from pair to pair)."""
        if self._calls is None:
            raise RuntimeError("RunWriter: submit() outside a writing() block")
        self._calls.submit(self._measure_and_write, make)

    def _measure_and_write(self, make: Callable[[], PairProducts]) -> None:
        m = self._measuring
        assert m is not None
        pair = make()
        rec = pair.reconstruction
        seen = m.in_view if pair.validity is None else (
            m.in_view & ~unmeasured_parts(pair.validity))
        # measured on the segmenter's outlines less its margin, at their colour edges
        # (the heights as written, float32: the models take the outlines from those)
        cores = object_outlines(pair.labels, pair.margin_px, pair.colour_bgr,
                                np.asarray(rec.height_mm, np.float32))
        blur_px, blur_pixels = edge_blur_px(cores, pair.colour_bgr)
        objects = measure_objects(rec.height_mm, cores, rec.xyz_belt_mm, px_per_mm=m.px_per_mm,
                                  belt_distance_mm=m.belt_distance_mm, in_view=seen,
                                  height_limit_mm=m.height_limit_mm, validity=pair.validity,
                                  baseline_mm=_positive(pair.record.get("baseline_mm")),
                                  nadir_px=m.nadir_px)
        self.files.write_arrays(pair.index, rec, pair.confidence, pair.colour_bgr, pair.labels,
                                objects, clouds=self.clouds,
                                record={**pair.record, "edge_blur_pixels": blur_pixels,
                                        **({"edge_blur_px": round(blur_px, 4)}
                                           if blur_px is not None else {})},
                                cloud_margin_px=round(OBJECT_CLOUD_MARGIN_MM * m.px_per_mm),
                                validity=pair.validity)

    def finish(self, summary: dict[str, Any], *, models_follow: bool = False
               ) -> dict[str, Any]:
        """Write ``pairs.csv``, ``objects.csv/json`` and ``summary.json`` (which lists the
        products written, the cloud mode and, under ``outputs``, how the PNGs were
        compressed); see :meth:`ProductWriter.finish`."""
        summary = {**summary, "products": list(self.products),
                   "clouds": {"mode": self.clouds, "object_margin_mm": OBJECT_CLOUD_MARGIN_MM},
                   "outputs": RunOutputs(png_compression=self.png_compression).record()}
        return self.files.finish(summary, models_follow=models_follow)


def _positive(value: Any) -> float | None:
    """``value`` as a float when it is a finite number above 0, else None (a pair's baseline,
    unknown or 0 for a pair that was not matched)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) and number > 0 else None
