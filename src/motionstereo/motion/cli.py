"""``motionstereo belt-motion CLIP --camera camera.yaml --belt belt.yaml --out motion.csv``.

Reads the clip, aligns every frame to the belt, measures the belt travel between frames
(markers / keypoints / dense fallback), recovers the frame timing (dropped frames, true frame
interval), runs the Kalman tracker on the corrected times and writes:

* ``motion.csv``: ``frame, t_s, travel_px, travel_mm, sigma_px, source, dropped`` (travel since
  the previous delivered frame; ``t_s`` the corrected time; ``dropped`` = frames missing before
  this one), then ``t_recorded_s, position_mm, speed_mm_s, note``;
* ``motion.png`` (beside the CSV, or ``--plot``): travel per frame and belt speed over time,
  dropped frames marked.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import logging
import math
import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.geometry import check_belt_camera, load_belt
from motionstereo.belt.rolling_shutter import estimate_line_time
from motionstereo.camera.formats import load_camera
from motionstereo.cli_types import int_at_least, positive_float
from motionstereo.errors import InputError
from motionstereo.log import ProgressReporter
from motionstereo.motion.bands import band_travels
from motionstereo.motion.loop import MotionRecord, measure_clip, to_gray
from motionstereo.motion.measure import BeltMotion
from motionstereo.motion.tracker import recover_and_smooth
from motionstereo.video.cli_options import add_folder_timing_arguments, folder_timing
from motionstereo.video.interlace import INTERLACE_MODES, first_fields, raw_region
from motionstereo.video.source import open_source

_log = logging.getLogger(__name__)

#: room across the belt ROI the frames hold when markers are looked for: markers along the
#: belt's edges reach past the ROI's inset (the renderer's exact ROI stops 15 mm inside the
#: belt; `markers` has 40 mm markers centred 32 mm in)
MARKER_ROOM_MM = 60.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of the ``belt-motion`` sub-command."""
    parser.add_argument("clip", help="video file or folder of images")
    parser.add_argument("--camera", required=True, help="camera.yaml (OpenCV FileStorage)")
    parser.add_argument("--belt", required=True, help="belt.yaml (belt geometry)")
    parser.add_argument("--allow-other-camera", action="store_true",
                        help="use a belt file made for another camera than --camera "
                        "(a warning instead of an error)")
    parser.add_argument("--out", required=True, help="output CSV (motion.csv)")
    parser.add_argument("--plot", help="output PNG (default: the CSV's name with .png)")
    parser.add_argument("--masks", help="folder of foreground masks NNNNNN.png in raw image "
                        "coordinates (0 belt, 1..254 objects, 255 static surroundings), e.g. "
                        "a renderer's truth/mask")
    parser.add_argument("--markers", metavar="DICT", default="auto",
                        help="ArUco dictionary of belt markers, e.g. DICT_4X4_100; auto "
                        "(default): looked for in the first frames and every 30th; none: "
                        "no markers")
    parser.add_argument("--no-cross-check", action="store_true",
                        help="skip the dense cross-check of the keypoint travel (faster)")
    parser.add_argument("--belt-speed-mm-s", type=positive_float,
                        help="known belt speed, to time clips whose timestamps were rewritten")
    parser.add_argument("--max-frames", type=int_at_least(2), help="stop after this many frames")
    parser.add_argument("--interlace", default="auto", choices=list(INTERLACE_MODES),
                        help="the video's fields (auto: told from the belt's motion; an "
                        "interlaced clip's frames are each their first field made whole, at "
                        "its instant)")
    parser.add_argument("--estimate-line-time", action="store_true",
                        help="estimate the rolling-shutter line time from the shear of the "
                        "belt texture (needs speed changes) and print it")
    add_folder_timing_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the sub-command; returns the exit code."""
    geometry, aligner, source, masks_dir = _open_inputs(args)
    px_per_mm = float(geometry.px_per_mm)
    view = aligner.geometry.roi  # the belt ROI and, with markers, the room across it
    x, y, w, h = geometry.roi
    belt_in_view = (x - view[0], y - view[1], w, h) if _wants_markers(args) else None
    motion = BeltMotion(marker_dictionary=args.markers, cross_check=not args.no_cross_check,
                        roi=belt_in_view)
    progress = ProgressReporter("belt-motion")
    with warnings.catch_warnings(record=True) as caught, progress:
        warnings.simplefilter("always")
        times, estimates, bands = _measure(args, source, motion, aligner, view,
                                           masks_dir, progress, belt_roi=belt_in_view)
    if len(times) < 2:
        raise InputError("need at least two frames", args.clip)

    nominal = 1.0 / source.nominal_fps if source.nominal_fps else None
    speed_px_s = args.belt_speed_mm_s * px_per_mm if args.belt_speed_mm_s else None
    timing, states = recover_and_smooth(np.array(times), estimates, px_per_mm=px_per_mm,
                                        nominal_interval_s=nominal, belt_speed_px_s=speed_px_s)
    out = Path(args.out)
    _write_motion_csv(out, times, estimates, timing, states, px_per_mm=px_per_mm)
    plot = Path(args.plot) if args.plot else out.with_suffix(".png")
    travel = np.array([e.travel_px if e is not None and e.ok else np.nan for e in estimates])
    img = plot_motion(timing.corrected_t_s, travel, np.array([s.speed_mm_s for s in states]),
                      timing.dropped_before, px_per_mm=px_per_mm)
    if not cv2.imwrite(str(plot), img):
        raise InputError("cannot write the plot", plot)
    _report(out, motion, timing, source, caught)
    if args.estimate_line_time:
        _report_line_time(bands, timing.corrected_t_s, aligner, geometry.roi,
                          estimate_line_time)
    unconf = int((~timing.confident).sum())
    if unconf:
        _log.info("note: dropped-frame count uncertain at %d frame(s) (belt stopped or not "
                  "measured)", unconf)
    return 0


def _open_inputs(args: argparse.Namespace) -> tuple[Any, FrameAligner, Any, Path | None]:
    """``(geometry, aligner, source, masks_dir)`` of the command's files, checked."""
    camera = load_camera(args.camera)
    geometry = load_belt(args.belt, camera=camera)
    other_camera = check_belt_camera(geometry, belt=args.belt, camera=args.camera,
                                     allow_other_camera=args.allow_other_camera)
    if other_camera:
        _log.warning("%s", other_camera)
    # markers along the belt's edges reach past its ROI's inset: with markers the frames
    # hold the belt ROI and MARKER_ROOM_MM across it (measured on the ROI alone)
    view = geometry
    if _wants_markers(args):
        view = replace(geometry, roi=_with_room_across(geometry, MARKER_ROOM_MM))
    aligner = FrameAligner(view, crop_to_roi=True)
    source = open_source(args.clip, **folder_timing(args).as_kwargs())
    if source.size is None:  # an image folder: the first image of another size is named
        source.expect_size(camera.image_size, "the camera's frames")
    if source.size is not None and tuple(source.size) != tuple(camera.image_size):
        raise InputError(
            f"frames are {source.size[0]}x{source.size[1]} but the camera is "
            f"{camera.width}x{camera.height}", args.camera)
    x, y, w, h = geometry.roi
    source, interlace = first_fields(source, args.interlace, region=raw_region(
        aligner.map_x[y : y + h, x : x + w], aligner.map_y[y : y + h, x : x + w],
        camera.image_size))
    for line in (interlace.note, interlace.warning):
        if line:
            _log.warning("%s", line)
    masks_dir = Path(args.masks) if args.masks else None
    if masks_dir is not None and not masks_dir.is_dir():
        raise InputError("mask folder not found", masks_dir)
    return geometry, aligner, source, masks_dir


def _wants_markers(args: argparse.Namespace) -> bool:
    """Whether markers are looked for (``--markers`` not ``none``)."""
    return args.markers.lower() != "none"


def _with_room_across(geometry: Any, room_mm: float) -> tuple[int, int, int, int]:
    """The belt ROI grown by ``room_mm`` on both sides across the belt (rows of the aligned
    image), within the aligned image."""
    x, y, w, h = geometry.roi
    room = round(room_mm * float(geometry.px_per_mm))
    top = max(y - room, 0)
    bottom = min(y + h + room, int(geometry.aligned_size[1]))
    return (x, top, w, bottom - top)


def _measure(
    args: argparse.Namespace, source: Any, motion: Any, aligner: FrameAligner,
    roi: tuple[int, int, int, int], masks_dir: Path | None, progress: ProgressReporter,
    *, belt_roi: tuple[int, int, int, int] | None = None,
) -> tuple[list[float], list, list[tuple[int, np.ndarray, np.ndarray]]]:
    """The belt-motion loop over the clip (:func:`~motionstereo.motion.loop.measure_clip`):
    ``roi`` is the part of the aligned image the frames hold, ``belt_roi`` the belt's within
    them (None: all of them); beyond the belt the label map is static.

    Returns:
        ``(times, estimates, bands)``: recorded times (s), one travel estimate per frame
        (None at the first), and with ``--estimate-line-time`` the band travels of each
        measured frame (``(frame, travel_px, sigma_px)``).
    """
    usable = _roi_crop(aligner.valid_mask, roi, aligner)
    if belt_roi is not None:
        bx, by, bw, bh = belt_roi
        on_belt = np.zeros(usable.shape, bool)
        on_belt[by : by + bh, bx : bx + bw] = True
        usable = usable & on_belt

    def labels(i: int, aligned: np.ndarray, _travel_px: float | None) -> np.ndarray:
        # label map: 0 belt, 1..254 objects, 255 static (outside the camera's view)
        fg = np.where(usable, 0, 255).astype(np.uint8)
        if masks_dir is not None:
            fg = np.where(fg == 0, _aligned_mask(masks_dir, i, aligner, roi), fg)
        return fg

    declared = getattr(source, "frame_count", None) or len(getattr(source, "files", ())) or None
    frames = source
    if args.max_frames is not None:
        declared = min(declared or args.max_frames, args.max_frames)
        frames = itertools.islice(source, args.max_frames)
    times: list[float] = []
    estimates: list = []
    bands: list[tuple[int, np.ndarray, np.ndarray]] = []
    prev: MotionRecord | None = None
    for rec in measure_clip(frames, motion, align=lambda f: aligner.align(to_gray(f)),
                            labels=labels):
        i, est = rec.index, rec.estimate
        estimates.append(est)
        times.append(rec.t_s)
        if i and rec.measured:
            _log.debug("frame %d: t %.4f s, travel %.3f +- %.3f px (%s)", i, rec.t_s,
                       est.travel_px, est.sigma_px, est.source)
        elif i:
            _log.debug("frame %d: t %.4f s, no travel measured (%s)", i, rec.t_s,
                       est.reason if est is not None else "no estimate")
        if args.estimate_line_time:
            if rec.measured and prev is not None:
                # the bands split the belt's rows (not the room across it)
                rows = (slice(belt_roi[1], belt_roi[1] + belt_roi[3]) if belt_roi is not None
                        else slice(None))
                travel_b, sigma_b, _ = band_travels(prev.gray[rows], rec.gray[rows], n_bands=8,
                                                    initial_px=est.travel_px,
                                                    foreground_prev=prev.labels[rows] != 0,
                                                    foreground_curr=rec.labels[rows] != 0)
                bands.append((i, travel_b, sigma_b))
            prev = rec
        progress("frames", i + 1, declared)
    return times, estimates, bands


def _write_motion_csv(
    out: Path, times: list[float], estimates: list, timing: Any, states: list, *,
    px_per_mm: float,
) -> None:
    """Write ``motion.csv`` (atomically: a ``.partial`` file renamed)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".partial")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "t_s", "travel_px", "travel_mm", "sigma_px", "source", "dropped",
                    "t_recorded_s", "position_mm", "speed_mm_s", "note"])
        for i, (e, s) in enumerate(zip(estimates, states, strict=True)):
            if i == 0:
                tr, sg, src, note = 0.0, 0.0, "start", ""
            elif e is not None and e.ok:
                tr, sg, src, note = e.travel_px, e.sigma_px, e.source, e.reason
            else:
                tr, sg, src = s.travel_px, s.travel_sigma_px, "predicted"
                note = e.reason if e is not None else ""
            if timing.repeated is not None and timing.repeated[i]:
                note = "repeats the previous capture" + (f"; {note}" if note else "")
            w.writerow([i, f"{timing.corrected_t_s[i]:.6f}", f"{tr:.5f}",
                        f"{tr / px_per_mm:.5f}", f"{sg:.5f}", src,
                        int(timing.dropped_before[i]), f"{times[i]:.6f}",
                        f"{s.position_mm:.4f}", f"{s.speed_mm_s:.3f}", note])
    tmp.replace(out)


def _report(out: Path, motion: Any, timing: Any, source: Any, caught: list) -> None:
    """Print the run's line; log its notes and the warnings caught (each once)."""
    failed = int(motion.counts.get("failed", 0))
    print(f"{out}: {len(timing.corrected_t_s)} frames, travel by {dict(motion.counts)}; "
          f"frame interval {timing.frame_interval_s * 1e3:.3f} ms ({timing.method}), "
          f"{timing.n_dropped} dropped frame(s)"
          + (f", {timing.n_repeated} repeated" if timing.n_repeated else "")
          + (" [timestamps rewritten]" if timing.timestamps_rewritten else ""))
    search = getattr(motion, "marker_search", None)
    if search is not None and search.found is not None:
        _log.info("note: belt markers found (%s, from frame %d): the travel is measured on "
                  "them", search.found, search.found_at)
    if timing.method == "nominal":
        _log.info("note: the timestamps were rewritten, so the frame interval is the nominal "
                  "one; give --belt-speed-mm-s to measure it from the belt")
    if source.stats.damaged:
        _log.warning("%d corrupt packet(s), %d undecodable frame(s) skipped",
                     source.stats.corrupt_packets, source.stats.corrupt_frames)
    seen = set()
    for wmsg in caught:
        text = str(wmsg.message)
        if text not in seen:
            seen.add(text)
            _log.warning("%s", text)
    if failed:
        _log.warning("%d frame(s) without a measured travel (source 'predicted')", failed)


def _report_line_time(
    bands: list, t_s: np.ndarray, aligner: FrameAligner, roi: tuple[int, int, int, int],
    estimate_line_time: Callable,
) -> None:
    """Line time from consecutive measured pairs' band travels (printed)."""
    if len(bands) < 3:
        _log.warning("line time: too few measured frame pairs")
        return
    x, y, w, h = roi
    map_y = aligner.map_y[y : y + h, x : x + w]
    edges = np.linspace(0, h, 9).astype(int)
    rows = np.array([float(np.median(map_y[a:b])) for a, b in itertools.pairwise(edges)])
    idx = np.array([b[0] for b in bands])
    D = np.array([b[1] for b in bands])
    S = np.array([b[2] for b in bands])
    dt = t_s[idx] - t_s[idx - 1]
    est = estimate_line_time(D, rows, dt, band_sigma_px=S)
    if est.ok:
        print(f"line time: {est.line_time_s * 1e6:.2f} +- {est.sigma_s * 1e6:.2f} us "
              f"({est.n_pairs} informative pairs)")
    else:
        _log.warning("line time: not estimated (%s)", est.reason)


def _roi_crop(
    full: np.ndarray, roi: tuple[int, int, int, int], aligner: FrameAligner
) -> np.ndarray:
    if not getattr(aligner, "crop_to_roi", False):
        return full
    x, y, w, h = roi
    return full[y : y + h, x : x + w]


def _aligned_mask(
    folder: Path, index: int, aligner: FrameAligner, roi: tuple[int, int, int, int]
) -> np.ndarray:
    path = folder / f"{index:06d}.png"
    m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if m is None:
        raise InputError("mask missing or unreadable", path)
    if m.ndim == 3:
        m = m[..., 0]
    if m.dtype != np.uint8:  # a bool / 16-bit mask: any non-zero is an object
        m = np.where(m != 0, 1, 0).astype(np.uint8)
    mx, my = aligner.map_x, aligner.map_y
    if getattr(aligner, "crop_to_roi", False):
        x, y, w, h = roi
        mx, my = mx[y : y + h, x : x + w], my[y : y + h, x : x + w]
    return cv2.remap(m, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=255)


def plot_motion(
    t_s: np.ndarray,
    travel_px: np.ndarray,
    speed_mm_s: np.ndarray,
    dropped: np.ndarray,
    *,
    px_per_mm: float,
    size: tuple[int, int] = (960, 540),
) -> np.ndarray:
    """A two-panel plot (travel per frame in mm, speed in mm/s, over time) as a BGR image.

    Args:
        t_s: ``(N,)`` corrected times, s.
        travel_px: ``(N,)`` measured travel, px (NaN where not measured).
        speed_mm_s: ``(N,)`` tracked speed, mm/s.
        dropped: ``(N,)`` frames dropped before each frame (marked in red).
        px_per_mm: scale.
        size: ``(width, height)`` of the image.

    Returns:
        ``(H, W, 3)`` uint8 image.
    """
    W, H = size
    img = np.full((H, W, 3), 255, np.uint8)
    t = np.asarray(t_s, float)
    panels = [
        ("travel per frame [mm]", np.asarray(travel_px, float) / px_per_mm, (180, 90, 0)),
        ("belt speed [mm/s]", np.asarray(speed_mm_s, float), (0, 120, 0)),
    ]
    left, right, top, gap = 80, 20, 30, 50
    ph = (H - top - gap - 40) // 2
    t0, t1 = float(np.nanmin(t)), float(np.nanmax(t))
    t1 = t1 if t1 > t0 else t0 + 1.0
    for k, (label, y, colour) in enumerate(panels):
        y0 = top + k * (ph + gap)
        cv2.rectangle(img, (left, y0), (W - right, y0 + ph), (0, 0, 0), 1)
        cv2.putText(img, label, (left, y0 - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1,
                    cv2.LINE_AA)
        finite = np.isfinite(y)
        if not finite.any():
            continue
        lo, hi = float(np.min(y[finite])), float(np.max(y[finite]))
        pad = 0.1 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
        lo, hi = lo - pad, hi + pad
        dec = max(0, 2 - math.floor(math.log10(max(hi - lo, 1e-9))))
        for frac in (0.0, 0.5, 1.0):
            val = lo + frac * (hi - lo)
            py = round(y0 + ph - frac * ph)
            cv2.putText(img, f"{val:.{dec}f}", (5, py + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                        (60, 60, 60), 1, cv2.LINE_AA)

        def xy(tt: float, yy: float, _y0: int = y0, _lo: float = lo, _hi: float = hi):
            px = left + (tt - t0) / (t1 - t0) * (W - left - right)
            py = _y0 + ph - (yy - _lo) / (_hi - _lo) * ph
            return round(px), round(py)

        pts = [xy(a, b) for a, b in zip(t, y, strict=True) if math.isfinite(b)]
        if len(pts) > 1:
            cv2.polylines(img, [np.array(pts, np.int32)], False, colour, 1, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 2, colour, -1)
        for tt, d in zip(t, dropped, strict=True):
            if d > 0:
                x = xy(tt, lo)[0]
                cv2.line(img, (x, y0 + 1), (x, y0 + ph - 1), (0, 0, 220), 1)
    cv2.putText(img, "t [s] (red: dropped frames before)", (left, H - 12),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"{t0:.2f}", (left, H - 28), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.putText(img, f"{t1:.2f}", (W - right - 40, H - 28), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                (0, 0, 0), 1)
    return img
