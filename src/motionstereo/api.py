"""The library's front door: reconstruct a clip from Python and look at what it made.

Three names cover a notebook's needs: :func:`reconstruct` (one camera over a moving belt),
:func:`reconstruct_binocular` (a calibrated rig) and :class:`Reconstruction` (a run folder:
its tables as pandas DataFrames, each pair's maps read on access). All three are exported by
:mod:`motionstereo`::

    >>> import motionstereo
    >>> rec = motionstereo.reconstruct("clip.mp4", camera="camera.yaml", belt="belt.yaml")
    >>> rec.tracks[["track_id", "length_mm", "width_mm", "max_height_mm"]]

This module imports only the standard library at import time (``import motionstereo`` stays
fast); the pipeline, OpenCV and pandas are imported by the calls that need them.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import json
import math
import tempfile
import warnings
from collections.abc import Callable, Iterator
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

from motionstereo.errors import InputError
from motionstereo.io.product_list import require_products

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

    from motionstereo.belt.geometry import BeltGeometry
    from motionstereo.camera.model import CameraModel
    from motionstereo.camera.rig import StereoRig
    from motionstereo.segment.base import Segmenter

__all__ = ["PairView", "Reconstruction", "reconstruct", "reconstruct_binocular"]

#: ``progress(stage, done, total)``, as the pipeline calls it
Progress = Callable[[str, int, int | None], None]

_SEGMENTATIONS = ("auto", "threshold", "belt-model", "masks", "onnx", "none")


def reconstruct(
    clip: str | Path,
    *,
    # the inputs and where the run goes
    camera: str | Path | CameraModel, belt: str | Path | BeltGeometry,
    out: str | Path | None = None, allow_other_camera: bool = False,
    # what is made
    models: bool = True, report: bool = True, products: str | list[str] | None = None,
    segmentation: str | Segmenter | None = "auto", masks: str | Path | None = None,
    onnx_model: str | Path | None = None, png_compression: int | None = None,
    # how an image folder is timed
    fps: float | None = None, timestamps_from_names: str | None = None,
    timestamps_csv: str | Path | None = None,
    # how the run goes
    progress: Progress | None = None, workers: int | None = None, resume: bool = True,
    inputs: dict[str, str] | None = None,
    **settings: Any,
) -> Reconstruction:
    """Reconstruct a clip of one camera over a moving belt (what ``motionstereo run`` does).

    Heights, depths, clouds and per-object measurements of every stereo pair are written to
    ``out`` (the layout of :mod:`motionstereo.pipeline.products`), then, with ``models``, one
    fused model per tracked object (``tracks.csv``). A rerun into the same ``out`` with the
    same clip and settings keeps the pairs already made (``resume``).

    Args:
        clip: video file, or a folder of images (timed by ``fps``,
            ``timestamps_from_names`` or ``timestamps_csv``; default: the folder's
            ``timestamps.csv``).
        camera: ``camera.yaml`` (any format :func:`~motionstereo.camera.formats.load_camera`
            reads) or a loaded :class:`~motionstereo.camera.model.CameraModel`.
        belt: ``belt.yaml`` (from ``motionstereo calibrate-belt``) or a loaded
            :class:`~motionstereo.belt.geometry.BeltGeometry`; a belt made for another
            camera than ``camera`` is refused unless ``allow_other_camera``.
        out: the output folder. ``None``: a new temporary folder, kept while the returned
            :class:`Reconstruction` (or a :class:`PairView` of it) exists and deleted when it
            is garbage-collected or the interpreter exits; pass a folder to keep the results
            (or copy ``rec.out`` with :func:`shutil.copytree`).
        allow_other_camera: use a belt file made for another camera than ``camera``.
        models: fuse the per-object models at the end (``tracks``); ``False`` leaves that to
            :meth:`Reconstruction.models`.
        report: write ``report.html`` at the end (:func:`motionstereo.report.report_after_run`:
            a report that cannot be made is one warning, never a failed run).
        products: the per-pair products written (``--products``, listed in ``summary.json``):
            names of :data:`~motionstereo.io.product_list.PRODUCTS`, a list or comma-separated
            (default: all); ``models`` needs heights, foreground, colour and confidence.
        segmentation: the segmenter that refines the objects: ``"auto"`` (the colour
            threshold segmenter, as ``--segmentation auto``), ``"threshold"``,
            ``"belt-model"``, ``"masks"`` (with ``masks``), ``"onnx"`` (with
            ``onnx_model``), ``"none"``/``None``, or a
            :class:`~motionstereo.segment.base.Segmenter` of your own.
        masks: folder of external masks ``NNNNNN.png`` (``segmentation="masks"``).
        onnx_model: ONNX segmentation model (``segmentation="onnx"``).
        png_compression: zlib level 0-9 of the product PNGs (``--png-compression``; None: the
            colour frame stored, the maps at 1); no result depends on it.
        fps: image folders: ``t_s = index / fps``, images in name order.
        timestamps_from_names: image folders: a pattern giving each image's time from its
            name (one group = seconds, two = seconds and nanoseconds).
        timestamps_csv: image folders: a CSV with columns ``t_s`` and ``file`` (or ``frame``).
        progress: ``progress(stage, done, total)`` callback, e.g. a
            :class:`motionstereo.log.ProgressReporter` (``console=True`` shows it on
            stderr). None: progress lines are INFO records of ``motionstereo.progress``,
            shown where logging is configured (``logging.basicConfig(level=logging.INFO)``).
        workers: threads that match pairs (default: one per CPU, at most 2); the products do
            not depend on it.
        resume: keep the pairs an earlier run into ``out`` completed with the same clip,
            geometry and settings.
        inputs: what ``summary.json`` records as the run's inputs (default: ``clip``,
            ``camera`` and ``belt`` as given).
        **settings: fields of :class:`~motionstereo.pipeline.monocular.PipelineConfig`,
            e.g. ``baseline_mm=62``, ``foreground="geometry"``, ``max_pairs=10``,
            ``line_time_s=3e-5``, ``clouds="objects"`` (each pair's PLY cloud holds only
            the objects; ``"none"``: no clouds).

    Returns:
        The run, as a :class:`Reconstruction`.

    Raises:
        InputError: an unknown setting (the message lists the valid ones), a bad value, an
            unreadable input, or another run writing into ``out``.

    Example:
        >>> rec = reconstruct("clip.mp4", camera="camera.yaml", belt="belt.yaml",
        ...                   out="OUT", baseline_mm=62, foreground="auto")
        >>> rec.summary["objects_found"], len(rec)
        (11, 11)
    """
    from motionstereo.pipeline.run import RunOutputs, run_clip

    config = _pipeline_config(settings, _RECONSTRUCT_KEYWORDS)
    timing = _folder_timing(fps, timestamps_from_names, timestamps_csv)
    _check_workers(workers)
    geometry = _belt_geometry(camera, belt, allow_other_camera=allow_other_camera)
    segmenter = _segmenter(segmentation, geometry, masks=masks, onnx_model=onnx_model)
    folder, temporary = _output_folder(out)
    summary = run_clip(clip, geometry, folder, config=config, segmenter=segmenter,
                       resume=resume, progress=progress, workers=workers, timing=timing,
                       inputs=_run_inputs(inputs, clip, camera, belt), models_follow=models,
                       outputs=RunOutputs(products=products, png_compression=png_compression))
    return _after_run(folder, temporary, summary, progress=progress, report=report)


#: :func:`reconstruct`'s own keywords (the rest are :class:`PipelineConfig` fields)
_RECONSTRUCT_KEYWORDS = ("out", "models", "segmentation", "progress", "masks", "onnx_model",
                         "fps", "timestamps_from_names", "timestamps_csv", "workers", "resume",
                         "allow_other_camera", "report", "inputs", "products",
                         "png_compression")


def _check_workers(workers: int | None) -> None:
    """Refuse a ``workers`` that is not an integer >= 1 (None: the default)."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise InputError(f"workers must be an integer >= 1, got {workers!r}")


def _run_inputs(inputs: dict[str, str] | None, clip: str | Path,
                camera: str | Path | CameraModel, belt: str | Path | BeltGeometry
                ) -> dict[str, str]:
    """What ``summary.json`` records as the run's inputs: ``inputs``, or by default ``clip``,
    ``camera`` and ``belt`` as given."""
    if inputs is not None:
        return inputs
    return {"clip": str(clip), "camera": _describe(camera), "belt": _describe(belt),
            "via": "motionstereo.reconstruct"}


def _segmenter(segmentation: str | Segmenter | None, geometry: BeltGeometry, *,
               masks: str | Path | None, onnx_model: str | Path | None) -> Segmenter | None:
    """The segmenter :func:`reconstruct`'s ``segmentation`` names (``"auto"``: the
    threshold segmenter), or the caller's own.

    Raises:
        InputError: an unknown name, or what the named segmenter refuses.
    """
    from motionstereo.pipeline.run import make_segmenter_for

    if segmentation is not None and not isinstance(segmentation, str):
        return segmentation
    name = "none" if segmentation is None else segmentation
    if name not in _SEGMENTATIONS:
        raise InputError(f"segmentation must be one of {', '.join(_SEGMENTATIONS)} or a "
                         f"Segmenter, got {segmentation!r}")
    return make_segmenter_for("threshold" if name == "auto" else name, geometry,
                              masks_dir=masks, onnx_model=onnx_model)


def _after_run(folder: Path, temporary: tempfile.TemporaryDirectory[str] | None,
               summary: dict[str, Any], *, progress: Progress | None,
               report: bool) -> Reconstruction:
    """The end of :func:`reconstruct`: the models stage when the run left it pending, the
    report, and the :class:`Reconstruction` (keeping a temporary ``folder`` alive)."""
    models_stage = None
    if summary.get("models") == "pending":  # summary.json says complete after the models
        from motionstereo.reconstruct.model_files import build_object_models

        models_stage = build_object_models(folder, progress=progress)
    if report:
        from motionstereo.report import report_after_run

        report_after_run(folder)
    rec = Reconstruction(folder)
    rec._temporary = temporary
    rec.models_stage = models_stage
    return rec


def reconstruct_binocular(
    left: str | Path,
    right: str | Path,
    *,
    rig: str | Path | StereoRig,
    belt: str | Path | BeltGeometry,
    out: str | Path | None = None,
    progress: Progress | None = None,
    fps: float | None = None,
    timestamps_from_names: str | None = None,
    timestamps_csv: str | Path | None = None,
    right_timestamps_from_names: str | None = None,
    right_timestamps_csv: str | Path | None = None,
    **settings: Any,
) -> Reconstruction:
    """Reconstruct the clips of a calibrated binocular rig (what ``run-binocular`` does).

    The products have the monocular layout on the rectified left grid; a binocular run has no
    per-object models (they need a monocular run's belt positions), so its ``tracks`` are
    empty.

    Args:
        left, right: the two cameras' videos, or image folders (paired by time stamp).
        rig: ``rig.yaml`` (from ``motionstereo calibrate-rig``) or a loaded
            :class:`~motionstereo.camera.rig.StereoRig`.
        belt: the left camera's ``belt.yaml`` or :class:`~motionstereo.belt.geometry.
            BeltGeometry` (the belt plane, for heights).
        out: the output folder (``None``: a temporary one, as in :func:`reconstruct`).
        progress: ``progress("pairs", done, None)`` after each pair.
        fps, timestamps_from_names, timestamps_csv: how image folders are timed (see
            :func:`reconstruct`); ``timestamps_csv`` is the left folder's.
        right_timestamps_from_names: the right folder's name pattern (default:
            ``timestamps_from_names``).
        right_timestamps_csv: the right folder's timestamps CSV.
        **settings: the fields of :class:`~motionstereo.pipeline.run_binocular.
            BinocularConfig` and ``resume`` (see :func:`~motionstereo.pipeline.
            run_binocular.run_binocular`): ``preset``,
            ``min_height_mm``, ``max_height_mm``, ``time_offset_s``, ``belt_speed_mm_s``,
            ``stride``, ``max_pairs``, ``clouds`` (``"all"``, ``"objects"``, ``"none"``),
            ``workers``, ``segmentation`` (as in :func:`reconstruct`, but no ``"masks"``;
            ``"onnx"`` with ``onnx_model``), ``products`` (as in :func:`reconstruct`).

    Returns:
        The run, as a :class:`Reconstruction`.

    Raises:
        InputError: an unknown setting (the message lists the valid ones), unreadable
            inputs, or no frame pair at all.

    Example:
        >>> rec = reconstruct_binocular("left.mp4", "right.mp4", rig="rig.yaml",
        ...                             belt="belt.yaml", out="OUT_BINO")
        >>> rec.pair(0).height_mm.shape
        (360, 640)
    """
    from motionstereo.belt.geometry import BeltGeometry, load_belt
    from motionstereo.camera.rig import StereoRig, load_rig
    from motionstereo.pipeline.run_binocular import BinocularConfig, run_binocular

    valid = [f.name for f in dataclasses.fields(BinocularConfig)] + ["resume"]
    own = ("out", "progress", "fps", "timestamps_from_names", "timestamps_csv",
           "right_timestamps_from_names", "right_timestamps_csv")
    _check_names(settings, valid, own, what="run_binocular's options")
    timing = _folder_timing(fps, timestamps_from_names, timestamps_csv)
    right_timing = _folder_timing(fps, right_timestamps_from_names or timestamps_from_names,
                                  right_timestamps_csv)
    stereo_rig = rig if isinstance(rig, StereoRig) else load_rig(rig)
    geometry = belt if isinstance(belt, BeltGeometry) else load_belt(belt,
                                                                      camera=stereo_rig.left)
    folder, temporary = _output_folder(out)
    run_binocular(left, right, stereo_rig, geometry, folder, progress=progress, timing=timing,
                  right_timing=right_timing, **settings)
    rec = Reconstruction(folder)
    rec._temporary = temporary
    return rec


class Reconstruction:
    """A finished run folder: its summary, its tables and its pairs.

    The tables are pandas DataFrames read from the folder's CSV files on first access;
    each pair's maps are read from its products when a :class:`PairView`'s attribute is
    first used, so a long run costs no memory until you look at it. Made by
    :func:`reconstruct`, :func:`reconstruct_binocular` or :meth:`open`.

    Attributes:
        out: the run folder (absolute).

    Example:
        >>> rec = Reconstruction.open("OUT")
        >>> len(rec), rec.summary["objects_found"]
        (11, 11)
        >>> [round(float(p.baseline_mm), 1) for p in rec][:3]
        [62.0, 62.0, 62.0]
    """

    def __init__(self, out: str | Path) -> None:
        """Open a finished run folder (see :meth:`open`)."""
        self.out = Path(out).absolute()
        self._temporary: tempfile.TemporaryDirectory[str] | None = None
        self._summary = _read_summary(self.out)
        self._tables: dict[str, pd.DataFrame] = {}
        #: what the models stage returned when the call that made this object ran it
        #: (``tracks``, ``skipped``, ``notes``: see
        #: :func:`~motionstereo.reconstruct.model_files.build_object_models`), else None
        self.models_stage: dict[str, Any] | None = None
        for name in ("pairs.csv", "objects.csv"):
            if not (self.out / name).is_file():
                raise InputError(f"incomplete run: {name} is missing although summary.json "
                                 "says complete", self.out)

    @classmethod
    def open(cls, out: str | Path) -> Reconstruction:
        """Read an existing run folder (made by ``motionstereo run``, ``run-binocular`` or
        :func:`reconstruct`).

        Args:
            out: the run folder.

        Returns:
            The run.

        Raises:
            InputError: the folder is missing, is not a run, or holds a run that did not
                finish (the message says which, and how to finish it).

        Example:
            >>> rec = Reconstruction.open("out/demo")
            >>> rec.objects.groupby("track_id")["max_height_mm"].median()
        """
        return cls(out)

    # ------------------------------------------------------------------ tables
    @property
    def summary(self) -> dict[str, Any]:
        """``summary.json``: counts (``pairs``, ``objects_found``), timings, the resolved
        configuration, the ``foreground`` record, warnings and notes.

        Example:
            >>> rec.summary["foreground"]["reason"]
        """
        return self._summary

    @property
    def binocular(self) -> bool:
        """Whether the run is a binocular one (no belt positions, no models)."""
        return self._summary.get("mode") == "binocular"

    @property
    def pairs(self) -> pd.DataFrame:
        """``pairs.csv``, one row per pair: ``pair``, ``left_frame``, ``right_frame``,
        ``baseline_mm``, ``status``, ``travel_px``, ``valid_fraction``, ``objects``,
        ``foreground``, ``segmentation_check`` ("" where segmenter and geometry agreed),
        ``scale_check`` ("" where the travel was the belt's or the objects' as the segmenter
        saw them)...

        Example:
            >>> rec.pairs[["pair", "baseline_mm", "valid_fraction", "foreground"]]
        """
        return self._table("pairs.csv")

    @property
    def objects(self) -> pd.DataFrame:
        """``objects.csv``, one row per object and pair: ``track_id``, ``length_mm``,
        ``width_mm``, ``max_height_mm``, ``volume_mm3``, ``whole_in_view``...

        Example:
            >>> rec.objects[rec.objects.whole_in_view].groupby("track_id").length_mm.median()
        """
        return self._table("objects.csv")

    @property
    def tracks(self) -> pd.DataFrame:
        """``tracks.csv``, one row per tracked object: its pairs, the median and IQR of the
        per-pair measurements over the pairs that see it whole, and its fused model's size.

        Empty, with the reason in ``.attrs["note"]`` (and a warning), when the models were
        not built, were built from another run in this folder, or cannot be (a binocular
        run); :meth:`models` builds them.

        Example:
            >>> rec.tracks[["track_id", "pairs", "max_height_mm", "model_volume_mm3"]]
        """
        note = self.models_missing()
        if note is not None:
            import pandas as pd

            from motionstereo.reconstruct.model_files import TRACK_COLUMNS

            empty = pd.DataFrame({c: pd.Series(dtype=_TRACK_TYPES.get(c, "float64"))
                                  for c in TRACK_COLUMNS})
            empty.attrs["note"] = note
            warnings.warn(f"{self.out}: no tracks: {note}", stacklevel=2)
            return empty
        return self._table("tracks.csv")

    def models_missing(self) -> str | None:
        """Why :attr:`tracks` is empty (None: the models were built from this run)."""
        if self.binocular or not (self.out / "frames.csv").is_file():
            return _NO_MODELS_NOTE.format(what="a binocular run" if self.binocular
                                          else "a run without frames.csv")
        if self._summary.get("pairs", 0) == 0:
            return "the run has no pairs"
        manifest = self.out / "models" / "manifest.json"
        if self._summary.get("models") == "pending":
            return "the models stage was interrupted: call .models() to build them"
        if not manifest.is_file() or not (self.out / "tracks.csv").is_file():
            return "the models were not built: call .models() (or `motionstereo models OUT`)"
        from motionstereo.reconstruct.model_files import _run_identity

        try:
            made_from = json.loads(manifest.read_text()).get("run")
        except (OSError, ValueError, AttributeError):
            made_from = None
        if made_from != _run_identity(self.out):
            return ("the models in this folder were made from an earlier run: call .models() "
                    "to rebuild them")
        return None

    def models(self, *, progress: Progress | None = None, report: bool = True,
               **options: Any) -> pd.DataFrame:
        """Fuse, measure and render one model per tracked object (``motionstereo models``).

        Skipped when the folder already holds models made with the same options from this
        run (``force=True`` redoes them). Like the command, it then writes ``report.html``
        again, with the tracks and models (``report=False``: not).

        Args:
            progress: ``progress("models", done, total)`` callback.
            report: write ``report.html`` again (a report that cannot be made is one
                warning, never a failure).
            **options: keyword options of
                :func:`~motionstereo.reconstruct.model_files.build_object_models`:
                ``voxel_mm``, ``min_views``, ``support_mm``, ``min_height_mm``,
                ``measured_only``, ``min_points``, ``render``, ``azimuths_deg``,
                ``elevations_deg``, ``view_size_px``, ``force``.

        Returns:
            The :attr:`tracks`.

        Raises:
            InputError: a binocular run, an unknown option or a bad value.

        Example:
            >>> rec.models(voxel_mm=2.0, render=False)
        """
        from motionstereo.reconstruct.model_files import build_object_models

        valid = [p for p in inspect.signature(build_object_models).parameters
                 if p not in ("out_dir", "progress")]
        _check_names(options, valid, ("progress",), what="build_object_models' options")
        note = self.models_missing()
        if self.binocular or not (self.out / "frames.csv").is_file():
            raise InputError(str(note), self.out)
        if not self._summary.get("pairs"):
            return self.tracks
        # summary.json says "models": "pending" and not complete until the models are written
        build_object_models(self.out, progress=progress, **options)
        self._summary = _read_summary(self.out)
        self._tables.pop("tracks.csv", None)
        if report:
            from motionstereo.report import report_after_run

            report_after_run(self.out)
        return self.tracks

    # ------------------------------------------------------------------ pairs
    def __len__(self) -> int:
        """The number of pairs."""
        return len(self.pairs)

    def __iter__(self) -> Iterator[PairView]:
        """The pairs in order, each a :class:`PairView` (its maps read on access)."""
        for row in self.pairs.to_dict("records"):
            yield PairView(self, row)

    def pair(self, index: int) -> PairView:
        """Pair ``index`` (the ``pair`` column of :attr:`pairs`, the products' file stem).

        Args:
            index: the pair's index.

        Returns:
            Its :class:`PairView`; the maps are read when first used.

        Raises:
            KeyError: the run has no such pair.

        Example:
            >>> p = rec.pair(5)
            >>> float(np.nanmax(p.height_mm))
            136.3
        """
        rows = self.pairs[self.pairs["pair"] == int(index)].to_dict("records")
        if not rows:
            have = self.pairs["pair"].tolist()
            span = f"{have[0]}..{have[-1]}" if have else "none"
            raise KeyError(f"no pair {index} in {self.out} (its pairs: {span})")
        return PairView(self, rows[0])

    def __repr__(self) -> str:
        note = self.models_missing()
        models = "built" if note is None else "none"
        return (f"Reconstruction({str(self.out)!r}: {self._summary.get('pairs', 0)} pairs, "
                f"{self._summary.get('objects_found', 0)} objects, models {models})")

    def _table(self, name: str) -> pd.DataFrame:
        if name not in self._tables:
            if name == "tracks.csv":
                from motionstereo.reconstruct.model_files import TRACK_COLUMNS

                types = {c: _TRACK_TYPES.get(c, "float64") for c in TRACK_COLUMNS}
            else:
                types = _TABLE_TYPES[name]
            self._tables[name] = _read_table(self.out / name, types)
        return self._tables[name]


class PairView:
    """One pair of a run; its maps are read from the products when first used (then kept).

    Maps are on the left (later) frame's aligned grid, ``(H, W)``.

    Attributes:
        run: the :class:`Reconstruction` it belongs to (kept alive by the view).
        index: the pair's index (the products' file stem, ``f"{index:06d}"``).
        left_frame, right_frame: the clip's frames of the pair (left = later).
        baseline_mm: the belt travel between them (binocular: the rig's baseline).
        status: ``"ok"``, or why the pair is unreliable.
        row: the pair's row of ``pairs.csv``, as a dict.

    Example:
        >>> p = rec.pair(0)
        >>> p.height_mm.dtype, p.colour_rgb.shape
        (dtype('float32'), (706, 1299, 3))
    """

    def __init__(self, run: Reconstruction, row: dict[str, Any]) -> None:
        self.run = run
        self.row = row
        self.index = int(row["pair"])
        self.left_frame = int(row["left_frame"])
        self.right_frame = int(row["right_frame"])
        self.baseline_mm = float(row["baseline_mm"])
        self.status = str(row["status"])

    @property
    def name(self) -> str:
        """The products' file stem, ``"000005"``."""
        return f"{self.index:06d}"

    @cached_property
    def record(self) -> dict[str, Any]:
        """``pairs/<pair>.json``: the full per-pair record (objects, timings, files)."""
        path = self.run.out / "pairs" / f"{self.name}.json"
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"unreadable pair record: {exc}", path) from exc

    @cached_property
    def height_mm(self) -> np.ndarray:
        """``(H, W)`` float32 height above the belt, mm (NaN invalid)."""
        return self._npy("height_mm")

    @cached_property
    def depth_mm(self) -> np.ndarray:
        """``(H, W)`` float32 real-camera Z, mm (NaN invalid)."""
        return self._npy("depth_mm")

    @cached_property
    def confidence(self) -> np.ndarray:
        """``(H, W)`` float32 matcher confidence, 0..1 (stored in steps of 1/255)."""
        import numpy as np

        return (self._png("confidence").astype(np.float32) / np.float32(255.0))

    @cached_property
    def validity(self) -> np.ndarray | None:
        """``(H, W)`` uint16 matcher validity bits (:mod:`motionstereo.stereo.result`); None
        for runs that wrote no validity maps (older runs, or ``--products`` without
        ``validity``)."""
        if not (self.run.out / "validity" / f"{self.name}.png").is_file():
            return None
        return self._png("validity")

    @cached_property
    def colour_rgb(self) -> np.ndarray:
        """``(H, W, 3)`` uint8 left aligned frame, RGB (ready for ``plt.imshow``)."""
        import numpy as np

        bgr = self._png("colour", colour=True)
        return np.ascontiguousarray(bgr[..., ::-1])

    @cached_property
    def foreground(self) -> np.ndarray:
        """``(H, W)`` uint16 track id of each pixel of the left frame's objects (0 = belt)."""
        return self._png("foreground")

    @property
    def objects(self) -> pd.DataFrame:
        """This pair's rows of :attr:`Reconstruction.objects`."""
        table = self.run.objects
        return table[table["pair"] == self.index].reset_index(drop=True)

    def __repr__(self) -> str:
        return (f"PairView(pair {self.index}: frames {self.left_frame} <- {self.right_frame}, "
                f"baseline {self.baseline_mm:.1f} mm, {self.status})")

    def _written(self, folder: str) -> None:
        """Refuse, naming ``--products``, a map the run did not write (``validity``, which
        older runs did not write either, is the caller's)."""
        product = {"height_mm": "heights", "depth_mm": "depth"}.get(folder, folder)
        require_products(self.run.out, (product,), stage=f"reading {folder}/{self.name}")

    def _npy(self, folder: str) -> np.ndarray:
        import numpy as np

        self._written(folder)
        path = self.run.out / folder / f"{self.name}.npy"
        try:
            return np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputError(f"unreadable map: {exc}", path) from exc

    def _png(self, folder: str, *, colour: bool = False) -> np.ndarray:
        import cv2

        if folder != "validity":
            self._written(folder)
        path = self.run.out / folder / f"{self.name}.png"
        image = cv2.imread(str(path), cv2.IMREAD_COLOR if colour else cv2.IMREAD_UNCHANGED)
        if image is None:
            raise InputError("missing or unreadable image", path)
        return image


# ---------------------------------------------------------------------- helpers
_NO_MODELS_NOTE = ("{what} has no per-object models: they need a monocular run's belt "
                   "positions (frames.csv)")
#: the integer (and bool) columns of ``tracks.csv`` (the rest of its TRACK_COLUMNS are float64)
_TRACK_TYPES = {"track_id": "int64", "pairs": "int64", "first_frame": "int64",
                "last_frame": "int64", "whole_views": "int64", "model_points": "int64",
                "resting_on_belt": "bool"}
#: table -> column -> type ("str" columns keep "" for empty; other columns are read as str)
_TABLE_TYPES: dict[str, dict[str, str]] = {
    "pairs.csv": {"pair": "int64", "left_frame": "int64", "right_frame": "int64",
                  "baseline_mm": "float64", "status": "str", "travel_px": "float64",
                  "travel_sigma_px": "float64", "belt_contact_mm": "float64",
                  "baseline_sigma_px": "float64", "valid_fraction": "float64",
                  "objects": "int64", "match_s": "float64", "foreground": "str",
                  "segmentation_check": "str", "scale_check": "str",
                  "static_px": "float64"},
    "objects.csv": {"pair": "int64", "left_frame": "int64", "track_id": "int64",
                    "length_mm": "float64", "width_mm": "float64", "max_height_mm": "float64",
                    "mean_height_mm": "float64", "volume_mm3": "float64",
                    "footprint_area_mm2": "float64", "centroid_x_mm": "float64",
                    "centroid_y_mm": "float64", "valid_fraction": "float64",
                    "whole_in_view": "bool", "peaks": "int64", "foot_height_mm": "float64",
                    "resting_on_belt": "bool", "outline_length_mm": "float64",
                    "outline_width_mm": "float64"},
}


def _read_table(path: Path, types: dict[str, str]) -> pd.DataFrame:
    """A product CSV as a DataFrame with the columns' real types (empty cells: NaN in
    numbers, "" in text)."""
    import pandas as pd

    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (OSError, ValueError) as exc:
        raise InputError(f"unreadable table: {exc}", path) from exc
    table = pd.DataFrame(index=raw.index)
    for column in raw.columns:
        kind = types.get(column, "str")
        values = raw[column]
        try:
            if kind == "bool":
                bad = set(values) - {"True", "False"}
                if bad:
                    raise ValueError(f"not True/False: {sorted(bad)[:3]}")
                table[column] = (values == "True").astype(bool)
            elif kind == "int64":
                table[column] = values.astype("int64")
            elif kind == "float64":
                table[column] = pd.to_numeric(values.mask(values == "")).astype("float64")
            else:
                table[column] = values.astype(str)
        except (TypeError, ValueError) as exc:
            raise InputError(f"column {column!r}: {exc}", path) from exc
    return table


def _read_summary(out: Path) -> dict[str, Any]:
    """The summary of a finished run in ``out``; why not, in the error."""
    if not out.is_dir():
        raise InputError("run folder not found", out)
    path = out / "summary.json"
    if not path.is_file():
        if any((out / "pairs").glob("*.json")) or (out / ".lock").exists():
            raise InputError("incomplete run: no summary.json (the run was stopped, or is "
                             "still running); run it again with the same settings to resume "
                             "it", out)
        raise InputError("not a motionstereo run folder (no summary.json)", out)
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"unreadable summary: {exc}", path) from exc
    if isinstance(summary, dict) and summary.get("complete") is not True \
            and summary.get("pairs_complete") is True and summary.get("models") == "pending":
        return summary  # the pairs are finished, the models stage was stopped: .models()
    if not isinstance(summary, dict) or summary.get("complete") is not True:
        raise InputError("incomplete run: summary.json does not say complete (the run did "
                         "not reach its end); run it again with the same settings to resume "
                         "it", out)
    return summary


def _check_names(given: dict[str, Any], valid: list[str], own: tuple[str, ...], *,
                 what: str) -> None:
    """Refuse keyword names that are neither ``valid`` nor ``own``, listing the valid ones."""
    unknown = sorted(set(given) - set(valid))
    if not unknown:
        return
    hints = []
    for name in unknown:
        close = difflib.get_close_matches(name, [*valid, *own], n=1)
        hints.append(f"{name!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
    raise InputError(f"unknown setting(s) {', '.join(hints)}; the settings are "
                     f"{what}: {', '.join(valid)}; and the keywords {', '.join(own)}")


def _pipeline_config(settings: dict[str, Any], own: tuple[str, ...]) -> Any:
    """A :class:`PipelineConfig` from keyword settings (checked by name, then by value)."""
    from motionstereo.pipeline.monocular import PipelineConfig

    fields = [f.name for f in dataclasses.fields(PipelineConfig)]
    _check_names(settings, fields, own, what="PipelineConfig's fields")
    try:
        return PipelineConfig(**settings)
    except TypeError as exc:  # e.g. max_pairs="3": compared with an int
        raise InputError(f"bad setting value: {exc}") from exc


def _folder_timing(fps: float | None, pattern: str | None, csv_path: str | Path | None
                   ) -> Any:
    """The :class:`~motionstereo.video.source.FolderTiming` of an image folder."""
    from motionstereo.video.source import FolderTiming, compile_name_pattern

    if fps is not None and (isinstance(fps, bool) or not isinstance(fps, int | float)
                            or not math.isfinite(fps) or fps <= 0):
        raise InputError(f"fps must be a finite number > 0, got {fps!r}")
    if pattern is not None:
        compile_name_pattern(pattern)
    return FolderTiming(fps=None if fps is None else float(fps), timestamps_from_names=pattern,
                        timestamps_csv=None if csv_path is None else str(csv_path))


def _belt_geometry(camera: str | Path | CameraModel, belt: str | Path | BeltGeometry, *,
                   allow_other_camera: bool) -> BeltGeometry:
    """The belt geometry with ``camera`` (:func:`~motionstereo.pipeline.run.load_inputs`: a
    belt made for another camera is refused)."""
    from motionstereo.pipeline.run import load_inputs

    return load_inputs(camera, belt, allow_other_camera=allow_other_camera,
                       override_hint="allow_other_camera=True")


def _output_folder(out: str | Path | None
                   ) -> tuple[Path, tempfile.TemporaryDirectory[str] | None]:
    """``out``, or a new temporary folder and the object that keeps it."""
    if out is not None:
        return Path(out), None
    temporary = tempfile.TemporaryDirectory(prefix="motionstereo-")
    return Path(temporary.name), temporary


def _describe(thing: object) -> str:
    """A path as given, or the type of a loaded object."""
    if isinstance(thing, str | Path):
        return str(thing)
    return f"{type(thing).__name__} object"
