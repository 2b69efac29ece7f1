"""Writers of the pipeline's products (the algorithms never touch files).

Layout of ``OUT``::

    pairs.csv                 pair, left_frame, right_frame, baseline_mm, status, ...
    frames.csv                per frame: times, travel, drops, belt position (pass 1)
    height_mm/<pair>.npy      float32 height above the belt (NaN invalid)
    height_mm/<pair>.png      uint16, value = round(10 * (height_mm + 1000)), 0 = invalid
    depth_mm/<pair>.npy       float32 real-camera Z
    depth_mm/<pair>.png       uint16, value = round(10 * depth_mm), 0 = invalid
    confidence/<pair>.png     uint8, 255 * confidence
    colour/<pair>.png         the left aligned frame
    foreground/<pair>.png     uint16 track ids of the left frame's objects (0 = belt)
    validity/<pair>.png       uint16 matcher validity bits (motionstereo.stereo.result)
    clouds/<pair>.ply         binary PLY, float32 xyz mm (belt frame), colour, confidence
                              (``--clouds``: all valid points, the objects' only, or none)
    pairs/<pair>.json         per-pair record (written last: a pair without it is redone)
    objects.csv, objects.json per-object measurements (length, width, heights, volume, ...)
    grid.npz                  where each output pixel comes from, and its ray (below)
    summary.json              timings, counts, configuration; written last of all:
                              "complete": true once every stage asked for is done (a
                              models stage that follows: "complete": false and
                              "models": "pending" until the models are written)
    run_settings.json         what the pairs present were made with (see ``run.run_clip``)

Each per-pair folder holds files only when the run wrote that product: ``--products``
(:data:`motionstereo.io.product_list.PRODUCTS`, default all; ``summary.json`` lists those
written). The PNGs keep 0.1 mm steps in 16 bits; the NPY files are exact. Every map is on the left
(later) frame's aligned grid, ``(H, W)``, the same for every pair of a run.

**Encodings in the PNGs.** ``height_mm``, ``depth_mm`` and ``confidence`` PNGs carry their
encoding in ``tEXt`` chunks (:class:`PngEncoding`, :func:`read_png_encoding`), so a PNG
copied out of its run still says what its values mean: ``physical = value * scale +
offset``, ``value == invalid`` is no measurement::

    motionstereo:encoding          height_mm = value / 10 - 1000; 0 = invalid
    motionstereo:quantity          height_mm
    motionstereo:units             mm
    motionstereo:scale             0.1
    motionstereo:offset            -1000.0
    motionstereo:invalid           0            ("none" for confidence: 0 is a value)
    motionstereo:products_version  3

**grid.npz** (:meth:`ProductWriter.write_grid`; read with
:func:`motionstereo.evaluate.reconstruction.load_grid`):

- ``map_x``, ``map_y``: ``(H, W)`` float32, raw camera-image pixels (column, row; pixel
  centres at integers; the distorted frame as the camera recorded it). Output pixel
  ``(u, v)`` of every map shows raw pixel ``(map_x[v, u], map_y[v, u])`` (they are
  ``cv2.remap``'s maps); values outside ``[0, W_raw - 1] x [0, H_raw - 1]`` lie outside the
  camera's view.
- ``pixel_to_ray``: ``(3, 3)`` float64, ``[u, v, 1]`` of an output pixel -> ray direction in
  the virtual belt camera's frame (X along the travel, Y = n x d across it, Z = the belt
  normal pointing at the belt; origin the camera centre). Monocular runs: ``inv(K_v)`` with
  ``K_v = [[f_v, 0, c_x], [0, f_v, c_y], [0, 0, 1]]``, the virtual camera's intrinsics in
  output pixels: ``f_v = Z_b * px_per_mm`` (px), ``(c_x, c_y)`` the nadir below the camera
  centre. Binocular runs: ``R_virtual_from_rectified @ inv(P1[:, :3])`` of the rectified left
  camera. The point ``h`` mm above the belt on the ray of ``(u, v)``: ``P = ray * (Z_b - h) /
  ray_z``, belt-frame ``(x, y, z) = (P_X, -P_Y, h)`` mm (x along the travel, y across, z up,
  origin on the belt below the camera centre); this is how ``clouds/`` and the models
  reconstruct points.
- ``belt_distance_mm``: ``()`` float64, ``Z_b``: camera centre to belt plane along its
  normal, mm.
- ``raw_size_px``: ``(2,)`` int, ``(width, height)`` of the raw frames, px.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numba
import numpy as np

from motionstereo.errors import InputError
from motionstereo.io.atomic import (
    save_npz_atomic,
    size_and_crc32,
    write_bytes_atomic,
    write_json_atomic,
    write_text_atomic,
)
from motionstereo.io.ply import PLY_VERTEX_BYTES, ply_header
from motionstereo.io.png import add_text_chunks, read_text_chunks
from motionstereo.io.product_list import PRODUCTS
from motionstereo.pipeline.monocular import CLOUD_MODES, MotionSummary, PairResult
from motionstereo.reconstruct.measure import ObjectMeasurement, tracks_off_belt
from motionstereo.stereo.result import STATIC

_log = logging.getLogger(__name__)

HEIGHT_PNG_OFFSET_MM = 1000.0
#: raised whenever what a finished pair's products hold changes (a run made by another
#: version is redone, not resumed): 2 = objects measured on their own outlines, from above;
#: 4 = the objects' separate tops counted (``peaks``); 5 = what reads below the belt blanked
#: (``BELOW_BELT``, ``below_belt_mm2``) and phantom objects of a compressed video dropped;
#: 6 = where the objects' faces meet the belt (``foot_height_mm``); 7 = the sizes of the
#: objects' whole outlines (``outline_length_mm``, ``outline_width_mm``); 8 = the belt's
#: surface by the unpainted match (``belt_cells_mm``); 9 = the low faces' fitted disparities
#: marked (validity bit ``SMOOTHED``), the belt's own heights' spread (``belt_noise_px``) and the
#: objects' edge blur (``edge_blur_px``)
PRODUCTS_VERSION = 9
PNG_STEPS_PER_MM = 10.0
PAIR_COLUMNS = ["pair", "left_frame", "right_frame", "baseline_mm", "status", "travel_px",
                "travel_sigma_px", "belt_contact_mm", "baseline_sigma_px", "valid_fraction",
                "objects", "match_s", "foreground", "segmentation_check", "scale_check",
                "static_px", "below_belt_mm2", "belt_noise_px", "edge_blur_px"]
OBJECT_COLUMNS = ["pair", "left_frame", "track_id", "length_mm", "width_mm", "max_height_mm",
                  "mean_height_mm", "volume_mm3", "footprint_area_mm2", "centroid_x_mm",
                  "centroid_y_mm", "valid_fraction", "whole_in_view", "at_height_limit",
                  "peaks", "foot_height_mm", "resting_on_belt", "outline_length_mm",
                  "outline_width_mm"]


#: belt kept around the objects in ``clouds="objects"``: their low rims and the belt they
#: stand on (an outline from the heights starts 2 mm above the belt), mm
OBJECT_CLOUD_MARGIN_MM = 5.0


@dataclass(frozen=True)
class PngEncoding:
    """How a product PNG's integers map to physical values: ``value * scale + offset``.

    Attributes:
        quantity: what the PNG holds, the product's folder name (``height_mm``...).
        units: of the decoded values (``mm``; ``1`` for a fraction).
        scale: physical units per integer step.
        offset: the physical value of integer 0 (before ``invalid`` applies).
        invalid: the integer that marks no measurement (None: every value is one).
        formula: the encoding in words, e.g. ``height_mm = value / 10 - 1000; 0 = invalid``.
    """

    quantity: str
    units: str
    scale: float
    offset: float
    invalid: int | None
    formula: str

    def text(self) -> dict[str, str]:
        """The ``tEXt`` chunks that state this encoding (see the module docstring)."""
        return {"motionstereo:encoding": self.formula,
                "motionstereo:quantity": self.quantity,
                "motionstereo:units": self.units,
                "motionstereo:scale": repr(float(self.scale)),
                "motionstereo:offset": repr(float(self.offset)),
                "motionstereo:invalid": "none" if self.invalid is None else str(self.invalid),
                "motionstereo:products_version": str(PRODUCTS_VERSION)}

    def decode(self, image: np.ndarray) -> np.ndarray:
        """Physical values (float32, NaN where ``invalid``) of a PNG's integers."""
        out = (image.astype(np.float64) * self.scale + self.offset).astype(np.float32)
        if self.invalid is not None:
            out[image == self.invalid] = np.nan
        return out

    @classmethod
    def from_text(cls, text: dict[str, str], source: str | Path | None = None
                  ) -> PngEncoding | None:
        """The encoding a PNG's text chunks state (None: they state none).

        Raises:
            InputError: the chunks are there but do not make an encoding.
        """
        if "motionstereo:scale" not in text:
            return None
        try:
            invalid = text.get("motionstereo:invalid", "none")
            encoding = cls(text["motionstereo:quantity"], text.get("motionstereo:units", ""),
                           float(text["motionstereo:scale"]),
                           float(text.get("motionstereo:offset", "0")),
                           None if invalid == "none" else int(invalid),
                           text.get("motionstereo:encoding", ""))
        except (KeyError, ValueError) as exc:
            raise InputError(f"bad motionstereo encoding in the PNG's text chunks: {exc}",
                             source) from None
        if not (np.isfinite(encoding.scale) and encoding.scale != 0
                and np.isfinite(encoding.offset)):
            raise InputError(f"bad motionstereo encoding scale {encoding.scale} / offset "
                             f"{encoding.offset}", source)
        return encoding


HEIGHT_PNG = PngEncoding("height_mm", "mm", 0.1, -1000.0, 0,
                         "height_mm = value / 10 - 1000; 0 = invalid")
DEPTH_PNG = PngEncoding("depth_mm", "mm", 0.1, 0.0, 0, "depth_mm = value / 10; 0 = invalid")
CONFIDENCE_PNG = PngEncoding("confidence", "1", 1.0 / 255.0, 0.0, None,
                             "confidence = value / 255 (0 to 1)")


def read_png_encoding(path: str | Path) -> PngEncoding | None:
    """The encoding a product PNG states in its text chunks (None for a PNG without them,
    e.g. one written before they were).

    Raises:
        InputError: not a readable PNG, a damaged chunk, or a bad encoding.
    """
    return PngEncoding.from_text(read_text_chunks(path), path)


def pair_record(result: PairResult) -> dict[str, Any]:
    """The fields of a motion-stereo pair's record (``pairs/<pair>.json``) its result gives."""
    return {
        "left_frame": result.pair.left.index,
        "right_frame": result.pair.right.index,
        "baseline_mm": round(result.baseline_mm, 6),
        "status": result.status,
        "travel_px": round(result.pair.travel_px, 6),
        "travel_sigma_px": round(result.pair.travel_sigma_px, 6),
        "belt_contact_mm": _contact_mm(result),
        "baseline_sigma_px": _baseline_sigma_px(result),
        "match_s": round(result.timings_s.get("match", 0.0), 4),
        "timings_s": result.timings_s,
        "foreground": result.foreground_mode,
        "margin_px": result.margin_px,
        "segmentation_check": result.check.describe(),
        "scale_check": getattr(result, "scale_check", ""),
        # only for a pair whose travel came from keypoints off a plain belt's texture
        **({"scale_from": result.scale_from} if getattr(result, "scale_from", "") else {}),
        "segmenter_missed_objects": result.check.missed_objects,
        "segmentation_disagrees": result.check.disagrees,
        "low_unconfirmed": result.check.low_unconfirmed,
        "static_px": int(np.count_nonzero(result.validity & STATIC)),
        "static_objects_dropped": getattr(result, "static_objects_dropped", 0),
        "below_belt_mm2": getattr(result, "below_belt_mm2", 0.0),
        # only where the pair was matched unpainted (a textured belt): the belt's surface
        **({"belt_cells_mm": [[None if not np.isfinite(v) else round(float(v), 2) for v in row]
                              for row in result.belt_cells_mm]}
           if getattr(result, "belt_cells_mm", None) is not None else {}),
        # only where the pair's unpainted check read enough belt: how precisely it matched
        **({"belt_noise_px": round(float(result.belt_noise_px), 5)}
           if getattr(result, "belt_noise_px", None) is not None else {}),
        "cross_shift_px": round(result.pair.cross_shift_px, 4),
        # only where the travels scattered beyond their sigmas (travel_sigma_px widened)
        **({"travel_scatter_px": round(result.pair.travel_scatter_px, 6)}
           if result.pair.travel_scatter_px > 0 else {}),
        # only where phantoms were dropped (pipeline.phantoms)
        **({"phantoms_dropped": result.check.phantoms_dropped,
            "phantom_px": result.check.phantom_px} if result.check.phantoms_dropped else {}),
    }


def objects_of_records(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of ``objects.csv``/``objects.json``: each pair's objects with its pair and
    left frame, and ``resting_on_belt`` (False for the tracks whose seen feet stand off the
    belt, :func:`~motionstereo.reconstruct.measure.tracks_off_belt`; their views are then
    not ``whole_in_view`` either: their sizes are those of a copy of the object scaled about
    the camera, not its own)."""
    off = tracks_off_belt(records)
    rows = []
    for r in records:
        for o in r["objects"]:
            resting = int(o["track_id"]) not in off
            rows.append({"pair": r["pair"], "left_frame": r["left_frame"], **o,
                         "whole_in_view": bool(o.get("whole_in_view", True)) and resting,
                         "resting_on_belt": resting})
    return rows


def pair_name(index: int) -> str:
    """File stem of a pair."""
    return f"{index:06d}"


class ProductWriter:
    """Writes pairs as they come; resumes a run that was interrupted.

    Args:
        out_dir: output folder.
        resume: keep pairs already complete (``pairs/<pair>.json`` present).
        products: the per-pair products :meth:`write_arrays` writes unless told otherwise
            (names of :data:`~motionstereo.io.product_list.PRODUCTS`; None: all).
    """

    def __init__(self, out_dir: str | Path, *, resume: bool = True,
                 products: tuple[str, ...] | None = None,
                 png_compression: int | None = None) -> None:
        self.out = Path(out_dir)
        self.products = PRODUCTS if products is None else tuple(products)
        self._png_maps = png_params(png_compression)
        self._png_colour = png_params(png_compression, colour=True)
        self._seen: set[int] = set()
        self.out.mkdir(parents=True, exist_ok=True)
        summary = self.out / "summary.json"
        if summary.exists():
            summary.unlink()  # an interrupted rerun must not look complete
        # nor may the report of the run before (motionstereo.report writes it at the end),
        # nor its scores against a truth (evaluation.json scored the products now redone)
        (self.out / "report.html").unlink(missing_ok=True)
        (self.out / "evaluation.json").unlink(missing_ok=True)
        folders = {"heights": "height_mm", "depth": "depth_mm"}
        for sub in [*(folders.get(p, p) for p in self.products if p != "clouds"), "pairs"]:
            (self.out / sub).mkdir(exist_ok=True)  # clouds/ when a cloud is written
        if not resume:  # every pair is redone: none of the old ones may survive
            for f in sorted((self.out / "pairs").glob("*.json")):
                self._remove_pair(f)

    def is_done(self, index: int) -> bool:
        """True when pair ``index`` was completely written by an earlier run and its products
        are intact.

        The pair's record lists every product with its size and CRC-32; a product missing,
        truncated or altered since makes the pair be redone (with a note). Either way the
        pair belongs to this run (:meth:`finish` removes the pairs no run call named).
        """
        self._seen.add(int(index))
        path = self.out / "pairs" / f"{pair_name(index)}.json"
        if not path.exists():
            return False
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            record = None
        damaged = _damaged_products(self.out, record)
        if damaged is None:
            return True
        _log.info("note: pair %d: %s; redoing it", index, damaged)
        path.unlink(missing_ok=True)
        return False

    def has_record(self, index: int) -> bool:
        """Whether pair ``index`` has a record (written now or by an earlier run)."""
        return (self.out / "pairs" / f"{pair_name(index)}.json").exists()

    def write_pair(
        self,
        result: PairResult,
        labels: np.ndarray,
        objects: list[ObjectMeasurement],
        *,
        clouds: str = "all",
        cloud_margin_px: int = 0,
    ) -> dict[str, Any]:
        """Write every product of one motion-stereo pair; returns its record (``clouds``,
        ``cloud_margin_px``: see :meth:`write_arrays`)."""
        return self.write_arrays(
            result.index, result.reconstruction, result.confidence, result.colour_bgr,
            labels, objects, clouds=clouds, cloud_margin_px=cloud_margin_px,
            validity=result.validity, record=pair_record(result))

    def write_arrays(
        self,
        index: int,
        rec: Any,
        confidence: np.ndarray,
        colour_bgr: np.ndarray,
        labels: np.ndarray,
        objects: list[ObjectMeasurement],
        *,
        record: dict[str, Any],
        clouds: str = "all",
        cloud_margin_px: int = 0,
        validity: np.ndarray | None = None,
        products: tuple[str, ...] | None = None,
    ) -> dict[str, Any]:
        """Write the products of one reconstruction (monocular or binocular).

        Args:
            index: the pair.
            rec: its reconstruction (``height_mm``, ``depth_mm``, ``xyz_belt_mm``).
            confidence: ``(H, W)`` matcher confidence, 0..1.
            colour_bgr: ``(H, W, 3)`` or ``(H, W)`` left aligned frame.
            labels: ``(H, W)`` track ids (0 = belt).
            objects: the pair's measurements.
            record: fields of the pair's record.
            clouds: the PLY cloud: ``"all"`` valid points, ``"objects"`` the valid points
                within ``cloud_margin_px`` of a labelled pixel, ``"none"`` no cloud (an
                earlier run's cloud of this pair is removed).
            cloud_margin_px: the belt kept around the objects with ``"objects"``, px.
            validity: ``(H, W)`` matcher validity bits.
            products: the products to write (names of
                :data:`~motionstereo.io.product_list.PRODUCTS`; None: all). The files of
                those left out are removed (an earlier run's are not this pair's any more).

        Returns:
            The pair's record, also written to ``pairs/<pair>.json``.
        """
        if clouds not in CLOUD_MODES:
            raise InputError(f"clouds must be one of {CLOUD_MODES}, got {clouds!r}")
        name = pair_name(index)
        self._seen.add(int(index))
        wanted = set(self.products if products is None else products)
        if "clouds" not in wanted:
            clouds = "none"
        # each file's size and CRC-32 for the record, taken from the bytes written
        files: dict[str, list[int]] = {}

        def put(product: str, rel: str, write: Callable[[Path], list[int]]) -> None:
            path = self.out / rel
            if product in wanted:
                path.parent.mkdir(exist_ok=True)
                files[rel] = write(path)
            else:
                path.unlink(missing_ok=True)  # an earlier run's: not this pair's any more

        maps = self._png_maps
        if validity is not None:
            put("validity", f"validity/{name}.png",
                lambda p: _write_png(p, validity.astype(np.uint16), params=maps))
        put("heights", f"height_mm/{name}.npy", lambda p: _save_npy(p, rec.height_mm))
        put("depth", f"depth_mm/{name}.npy", lambda p: _save_npy(p, rec.depth_mm))
        put("heights", f"height_mm/{name}.png", lambda p: _write_png(
            p, _png16(rec.height_mm, HEIGHT_PNG_OFFSET_MM), encoding=HEIGHT_PNG, params=maps))
        put("depth", f"depth_mm/{name}.png", lambda p: _write_png(
            p, _png16(rec.depth_mm), encoding=DEPTH_PNG, params=maps))
        put("confidence", f"confidence/{name}.png", lambda p: _write_png(
            p, np.clip(np.nan_to_num(confidence) * 255, 0, 255).astype(np.uint8),
            encoding=CONFIDENCE_PNG, params=maps))
        put("colour", f"colour/{name}.png",
            lambda p: _write_png(p, colour_bgr, params=self._png_colour))
        put("foreground", f"foreground/{name}.png", lambda p: _write_png(  # > 255 tracks
            p, np.clip(labels, 0, 65535).astype(np.uint16), params=maps))
        valid = np.isfinite(rec.height_mm)
        cloud = self.out / "clouds" / f"{name}.ply"
        if clouds == "none":
            cloud.unlink(missing_ok=True)  # an earlier run's: not this pair's any more
        else:
            keep = valid if clouds == "all" else valid & object_cloud_mask(labels,
                                                                           cloud_margin_px)
            cloud.parent.mkdir(parents=True, exist_ok=True)
            files[f"clouds/{name}.ply"] = _put(cloud, _cloud_bytes(keep, rec.xyz_belt_mm,
                                                                  colour_bgr, confidence))
        # the record lists the files in this order (as it always has)
        written = [f"{sub}/{name}{ext}" for sub, ext in _RECORD_ORDER]
        full = {
            "pair": index, "left_frame": index, "right_frame": index, "baseline_mm": 0.0,
            "status": "ok", "travel_px": 0.0, "travel_sigma_px": 0.0, "match_s": 0.0,
            **record,
            "valid_fraction": round(float(valid.mean()), 6),
            "clouds": clouds,
            "objects": [o.to_dict() for o in objects],
            "files": {rel: files[rel] for rel in written if rel in files},
        }
        # the record last: a pair whose products did not all land is redone on resume
        write_json_atomic(self.out / "pairs" / f"{name}.json", full)
        return full

    def write_grid(self, map_x: np.ndarray, map_y: np.ndarray, pixel_to_ray: np.ndarray,
                   belt_distance_mm: float, *, raw_size_px: tuple[int, int] | None = None
                   ) -> None:
        """``grid.npz``: where each output pixel comes from, and its ray in the belt frame.

        Args:
            map_x, map_y: ``(H, W)`` raw (distorted) pixel coordinates of each output pixel.
            pixel_to_ray: ``(3, 3)``: ``[u, v, 1]`` of an output pixel -> ray direction in the
                virtual belt camera frame (X along travel, Y = n x d, Z = n); the point of
                height ``h`` on it is ``ray * (Z_b - h) / ray_z``.
            belt_distance_mm: ``Z_b``.
            raw_size_px: ``(width, height)`` of the raw frames: which output pixels the camera
                sees (an object touching one it does not see is cut by the field of view).
        """
        extra = {} if raw_size_px is None else {"raw_size_px": np.asarray(raw_size_px, int)}
        save_npz_atomic(self.out / "grid.npz", map_x=np.asarray(map_x, np.float32),
                        map_y=np.asarray(map_y, np.float32),
                        pixel_to_ray=np.asarray(pixel_to_ray),
                        belt_distance_mm=np.float64(belt_distance_mm), **extra)

    def write_frames(self, motion: MotionSummary, px_per_mm: float) -> None:
        """``frames.csv``: the pass-1 motion of every frame."""
        fh = io.StringIO(newline="")
        w = csv.writer(fh)
        w.writerow(["frame", "t_recorded_s", "t_s", "travel_px", "travel_mm", "sigma_px",
                    "source", "dropped", "position_mm", "speed_mm_s", "note"])
        for f in motion.frames:
            w.writerow([f.index, f"{f.t_recorded_s:.6f}", f"{f.t_s:.6f}",
                        f"{f.travel_px:.5f}", f"{f.travel_px / px_per_mm:.5f}",
                        f"{f.sigma_px:.5f}", f.source, f.dropped_before,
                        f"{f.position_px / px_per_mm:.4f}",
                        f"{f.speed_px_s / px_per_mm:.3f}", f.note])
        write_text_atomic(self.out / "frames.csv", fh.getvalue())

    def finish(self, summary: dict[str, Any], *, models_follow: bool = False
               ) -> dict[str, Any]:
        """Write ``pairs.csv``, ``objects.csv/json`` from the per-pair records, then the summary.

        The summary says ``"pairs_complete": true``; ``"complete": true`` as well unless
        ``models_follow`` (and there are pairs), when it says ``"complete": false, "models":
        "pending"`` until the models stage
        (:func:`~motionstereo.reconstruct.model_files.build_object_models`) has written its
        products and then the summary, last of all: a run stopped during that stage does not
        look finished.
        """
        self._remove_stale_pairs()
        records = [json.loads(p.read_text()) for p in sorted((self.out / "pairs").glob("*.json"))]
        fh = io.StringIO(newline="")
        w = csv.writer(fh)
        w.writerow(PAIR_COLUMNS)
        for r in records:
            w.writerow([r["pair"], r["left_frame"], r["right_frame"], r["baseline_mm"],
                        r["status"], r["travel_px"], r["travel_sigma_px"],
                        r.get("belt_contact_mm", ""), r.get("baseline_sigma_px", ""),
                        r["valid_fraction"],
                        len(r["objects"]), r["match_s"], r.get("foreground", ""),
                        r.get("segmentation_check", ""), r.get("scale_check", ""),
                        r.get("static_px", ""), r.get("below_belt_mm2", ""),
                        r.get("belt_noise_px", ""), r.get("edge_blur_px", "")])
        write_text_atomic(self.out / "pairs.csv", fh.getvalue())
        objects = objects_of_records(records)
        fh = io.StringIO(newline="")
        dw = csv.DictWriter(fh, fieldnames=OBJECT_COLUMNS)
        dw.writeheader()
        for o in objects:
            dw.writerow({k: (round(o[k], 4) if isinstance(o[k], float) else o[k])
                         for k in OBJECT_COLUMNS if k in o})
        write_text_atomic(self.out / "objects.csv", fh.getvalue())
        write_json_atomic(self.out / "objects.json", objects, indent=1)
        pending = models_follow and bool(records)
        summary = {**summary, "pairs": len(records),
                   "objects_found": sum(len(r["objects"]) for r in records),
                   **({"models": "pending"} if pending else {}),
                   "pairs_complete": True, "complete": not pending}
        self.write_summary(summary)
        return summary

    def kept_records(self) -> list[dict[str, Any]]:
        """The records of the pairs this run made or kept, in pair order."""
        records = []
        for index in sorted(self._seen):
            path = self.out / "pairs" / f"{pair_name(index)}.json"
            if path.is_file():
                records.append(json.loads(path.read_text()))
        return records

    def _remove_stale_pairs(self) -> None:
        """Remove the pairs an earlier run wrote that this run did not make or keep (a redo
        with settings that give fewer pairs)."""
        for path in sorted((self.out / "pairs").glob("*.json")):
            try:
                index = int(path.stem)
            except ValueError:
                continue
            if index not in self._seen:
                self._remove_pair(path)
        # products no record lists: a run killed between a pair's products and its record,
        # and half-written files (``.part``) of a killed write
        kept = {pair_name(i) for i in self._seen
                if (self.out / "pairs" / f"{pair_name(i)}.json").is_file()}
        for sub in {sub for sub, _ in _PAIR_PRODUCTS} | {"pairs"}:
            folder = self.out / sub
            if not folder.is_dir():
                continue
            for path in folder.iterdir():
                stem = path.name.split(".", 1)[0]
                if path.is_file() and (path.name.endswith(".part") or (
                        len(stem) == 6 and stem.isdigit() and stem not in kept)):
                    path.unlink(missing_ok=True)

    def _remove_pair(self, record_path: Path) -> None:
        """Remove one pair's record and every product it lists (or would have)."""
        try:
            files = json.loads(record_path.read_text()).get("files", {})
        except (OSError, ValueError, AttributeError):
            files = {}
        name = record_path.stem
        for rel in [*files, *(f"{sub}/{name}{ext}" for sub, ext in _PAIR_PRODUCTS)]:
            (self.out / rel).unlink(missing_ok=True)
        record_path.unlink(missing_ok=True)

    def write_summary(self, summary: dict[str, Any]) -> None:
        """Write ``summary.json`` atomically."""
        write_json_atomic(self.out / "summary.json", summary, indent=1, default=_json_default)


def update_summary(out_dir: str | Path, **fields: Any) -> dict[str, Any]:
    """Set ``fields`` in a finished run's ``summary.json`` (atomically); returns it."""
    path = Path(out_dir) / "summary.json"
    summary = {**json.loads(path.read_text()), **fields}
    write_json_atomic(path, summary, indent=1, default=_json_default)
    return summary


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot serialise {type(value)}")


def _png16(values_mm: np.ndarray, offset_mm: float = 0.0) -> np.ndarray:
    """uint16 ``round(10 * (values_mm + offset_mm))``, 0 where that is not finite or lies
    outside [1, 65535]; the offset added in the values' own type (as ``values_mm +
    offset_mm`` does), the rest in float64."""
    values = np.asarray(values_mm)
    if values.dtype in (np.float32, np.float64) and values.ndim == 2:
        return _png16_kernel(np.ascontiguousarray(values), values.dtype.type(offset_mm),
                             PNG_STEPS_PER_MM)
    v = np.asarray(values + offset_mm, dtype=np.float64) * PNG_STEPS_PER_MM
    ok = np.isfinite(v) & (v >= 0.5) & (v < 65535.5)
    out = np.zeros(v.shape, np.uint16)
    out[ok] = np.rint(v[ok]).astype(np.uint16)
    return out


@numba.njit(cache=True, nogil=True)
def _png16_kernel(values, offset, steps):  # pragma: no cover - numba
    h, w = values.shape
    out = np.zeros((h, w), np.uint16)
    for y in range(h):
        for x in range(w):
            v = np.float64(values[y, x] + offset) * steps
            if np.isfinite(v) and 0.5 <= v < 65535.5:
                out[y, x] = np.uint16(np.rint(v))
    return out


#: the order a pair's record lists its files in
_RECORD_ORDER = (("height_mm", ".npy"), ("depth_mm", ".npy"), ("height_mm", ".png"),
                 ("depth_mm", ".png"), ("confidence", ".png"), ("colour", ".png"),
                 ("foreground", ".png"), ("validity", ".png"), ("clouds", ".ply"))
#: every per-pair product: (folder, extension)
_PAIR_PRODUCTS = (("height_mm", ".npy"), ("height_mm", ".png"), ("depth_mm", ".npy"),
                  ("depth_mm", ".png"), ("confidence", ".png"), ("colour", ".png"),
                  ("foreground", ".png"), ("validity", ".png"), ("clouds", ".ply"))


def _size_and_crc(path: Path) -> list[int]:
    """``[size, crc32]`` of a file."""
    return size_and_crc32(path)


def _damaged_products(out: Path, record: dict[str, Any] | None) -> str | None:
    """What is wrong with a finished pair's products (None: nothing)."""
    if record is None:
        return "its record is unreadable"
    for rel, expected in record.get("files", {}).items():
        path = out / rel
        if not path.is_file():
            return f"{rel} is missing"
        if path.stat().st_size != expected[0]:
            return f"{rel} has {path.stat().st_size} bytes, {expected[0]} were written"
        if _size_and_crc(path)[1] != expected[1]:
            return f"{rel} changed since it was written"
    return None


def _put(path: Path, data: Any) -> list[int]:
    """Write ``data`` (bytes-like) whole or not at all; its ``[size, CRC-32]`` (those of the
    file, taken from the bytes in memory: nothing is read back)."""
    view = memoryview(data).cast("B")
    write_bytes_atomic(path, view)  # type: ignore[arg-type]
    return [view.nbytes, zlib.crc32(view)]


def _save_npy(path: Path, array: np.ndarray) -> list[int]:
    """An ``.npy`` file (float32), whole or not at all; its ``[size, CRC-32]``."""
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(array, np.float32))
    return _put(path, buffer.getbuffer())


#: the zlib levels ``--png-compression`` takes
PNG_LEVELS = range(10)
#: the default: the colour frame stored (zlib buys it only 1.8x, for 9x the time), the maps
#: (heights, depth, confidence, labels, validity: 10-200x smaller compressed) at level 1
DEFAULT_PNG_LEVELS = {"colour": 0, "maps": 1}


def check_png_compression(level: int | None) -> None:
    """Refuse a PNG compression level that is not None or an integer 0-9.

    Raises:
        InputError: naming ``--png-compression`` and the value.
    """
    if level is None:
        return
    if isinstance(level, bool) or not isinstance(level, int | np.integer) or (
            int(level) not in PNG_LEVELS):
        raise InputError(f"--png-compression must be an integer 0-9 (0: stored, fastest; "
                         f"9: smallest), got {level!r}")


def png_compression_record(level: int | None) -> dict[str, int] | int:
    """``summary.json``'s record of a PNG compression level (None: the default's levels)."""
    return dict(DEFAULT_PNG_LEVELS) if level is None else int(level)


def png_params(level: int | None, *, colour: bool = False) -> list[int]:
    """``cv2.imencode`` parameters of a product PNG at zlib ``level`` (None: the default,
    :data:`DEFAULT_PNG_LEVELS`; ``colour``: the colour frame).

    Level 0 stores the rows unfiltered (a filter only helps compression); levels 1-9 use
    the ``sub`` filter and zlib's default strategy: on a 1280x720 run's products that is
    faster and smaller than OpenCV's own default (level 1, RLE strategy: 1.83 MB and 78 ms
    of CPU for a pair's six PNGs, against 1.48 MB and 71 ms), while letting libpng choose
    a filter per row costs twice as much (docs/performance.md).
    """
    check_png_compression(level)
    if level is None:
        level = DEFAULT_PNG_LEVELS["colour" if colour else "maps"]
    if level == 0:
        return [cv2.IMWRITE_PNG_COMPRESSION, 0, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]
    return [cv2.IMWRITE_PNG_COMPRESSION, int(level), cv2.IMWRITE_PNG_STRATEGY,
            cv2.IMWRITE_PNG_STRATEGY_DEFAULT, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]


def _write_png(path: Path, image: np.ndarray, *, encoding: PngEncoding | None = None,
               params: list[int] | None = None) -> list[int]:
    """A PNG, whole or not at all; with ``encoding``, its text chunks before the pixels;
    ``params``: ``cv2.imencode``'s (:func:`png_params`; None: OpenCV's default). Its
    ``[size, CRC-32]``."""
    ok, encoded = cv2.imencode(".png", image, params or [])
    if not ok:
        raise InputError(f"cannot encode a {image.dtype} image of shape {image.shape} as PNG",
                         path)
    if encoding is None:
        return _put(path, encoded)
    return _put(path, add_text_chunks(encoded.tobytes(), encoding.text()))


def _cloud_bytes(keep: np.ndarray, xyz_mm: np.ndarray, colour_bgr: np.ndarray,
                 confidence: np.ndarray) -> np.ndarray:
    """The PLY of the ``keep`` pixels' points, colours and confidences (row by row), as
    :func:`~motionstereo.io.ply.write_ply` writes it (the same bytes), made in one pass."""
    bgr = colour_bgr if colour_bgr.ndim == 3 else np.repeat(colour_bgr[:, :, None], 3, axis=2)
    n = int(np.count_nonzero(keep))
    header = ply_header(n)
    out = np.empty(len(header) + n * PLY_VERTEX_BYTES, np.uint8)
    out[: len(header)] = np.frombuffer(header, np.uint8)
    _gather_vertices(np.ascontiguousarray(keep), np.ascontiguousarray(xyz_mm, np.float32),
                     np.ascontiguousarray(bgr, np.uint8),
                     np.ascontiguousarray(confidence, np.float32), out[len(header):])
    return out


@numba.njit(cache=True, nogil=True)
def _gather_vertices(keep, xyz, bgr, confidence, out):  # pragma: no cover - numba
    # little-endian float32 x y z, uint8 r g b, float32 confidence per kept pixel
    h, w = keep.shape
    f = np.empty(4, np.float32)
    b = f.view(np.uint8)
    k = 0
    for y in range(h):
        for x in range(w):
            if not keep[y, x]:
                continue
            f[0] = xyz[y, x, 0]
            f[1] = xyz[y, x, 1]
            f[2] = xyz[y, x, 2]
            f[3] = confidence[y, x]
            for i in range(12):
                out[k + i] = b[i]
            out[k + 12] = bgr[y, x, 2]
            out[k + 13] = bgr[y, x, 1]
            out[k + 14] = bgr[y, x, 0]
            for i in range(4):
                out[k + 15 + i] = b[12 + i]
            k += 19


def resolve_cloud_mode(clouds: str | None, write_clouds: bool = True) -> str:
    """The cloud mode of ``clouds`` (None: ``"all"``) and the older flag ``write_clouds``
    (False is ``"none"``).

    Raises:
        InputError: an unknown mode, or ``write_clouds=False`` with ``clouds="objects"``.
    """
    mode = clouds or "all"
    if mode not in CLOUD_MODES:
        raise InputError(f"clouds must be one of {CLOUD_MODES}, got {clouds!r}")
    if not write_clouds:
        if mode == "objects":
            raise InputError("write_clouds=False (--no-clouds) contradicts clouds='objects'")
        return "none"
    return mode


def object_cloud_mask(labels: np.ndarray, margin_px: int) -> np.ndarray:
    """``(H, W)`` bool: the labelled pixels (``labels != 0``) and those within ``margin_px``
    of one (Euclidean distance between pixel centres), the pixels whose points
    ``clouds="objects"`` keeps."""
    mask = (np.asarray(labels) != 0).astype(np.uint8)
    r = int(margin_px)
    if r > 0 and mask.any():
        yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
        mask = cv2.dilate(mask, (xx * xx + yy * yy <= r * r).astype(np.uint8))
    return mask.astype(bool)


def decode_product_png(path: str | Path, *, expect: PngEncoding | None = None
                       ) -> tuple[np.ndarray, PngEncoding]:
    """Physical values (float32, NaN invalid) of a ``height_mm``, ``depth_mm`` or
    ``confidence`` PNG, by the encoding its text chunks state.

    Args:
        path: the PNG.
        expect: the product it must be; also the encoding of a PNG without text chunks
            (written before they were). None: any product, but its chunks must say which.

    Returns:
        ``(values, encoding)``.

    Raises:
        InputError: unreadable, without an encoding and no ``expect``, another quantity
            than ``expect``, or of the wrong bit depth.
    """
    encoding = read_png_encoding(path) or expect
    if encoding is None:
        raise InputError("the PNG states no motionstereo encoding (no text chunks)", path)
    if expect is not None and encoding.quantity != expect.quantity:
        raise InputError(f"the PNG holds {encoding.quantity}, not {expect.quantity}", path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    depth = np.uint8 if encoding.quantity == "confidence" else np.uint16
    if img is None or img.dtype != depth or img.ndim != 2:
        raise InputError(f"not a one-channel {np.dtype(depth).itemsize * 8}-bit "
                         f"{encoding.quantity} PNG", path)
    return encoding.decode(img), encoding


def decode_height_png(path: str | Path) -> np.ndarray:
    """Height (mm, NaN invalid) from a ``height_mm/<pair>.png``, by the encoding its text
    chunks state (:data:`HEIGHT_PNG` for one written before they were)."""
    return decode_product_png(path, expect=HEIGHT_PNG)[0]


#: a measured travel uncertain by more than this share of itself is no travel the belt-contact
#: correction can rescale: the match searched disparities about a travel that may lie
#: anywhere (oblique-sd's first pair, 19 frames apart with no travel measured between: sigma
#: 1333 px on 37, rescaled to a baseline 86 % short and "0.99 px" sure, its heights 72 mm off)
BEYOND_CONTACT_RESCUE_SHARE = 0.1


def _baseline_sigma_px(result: Any) -> float:
    """Uncertainty of the travel the pair's heights were computed with, aligned px: the
    belt-contact correction's (its floor's) where it rescaled the travel, else the measured
    travel's (``travel_sigma_px``, which on a plain belt covers the objects' height bias);
    the measured travel's where that is beyond :data:`BEYOND_CONTACT_RESCUE_SHARE`."""
    contact = getattr(result, "belt_contact", None)
    travel_sigma = float(result.pair.travel_sigma_px)
    if contact is None or not contact.applied or not np.isfinite(contact.travel_sigma_px):
        return round(travel_sigma, 6)
    if travel_sigma > BEYOND_CONTACT_RESCUE_SHARE * abs(result.pair.travel_px):
        return round(max(travel_sigma, float(contact.travel_sigma_px)), 6)
    return round(float(contact.travel_sigma_px), 6)


def _contact_mm(result: Any) -> float | str:
    """The objects' floor height the baseline was corrected by ('' when not corrected)."""
    contact = getattr(result, "belt_contact", None)
    return round(contact.floor_height_mm, 3) if contact is not None and contact.applied else ""
