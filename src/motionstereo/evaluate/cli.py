"""``motionstereo evaluate OUT --truth SYNTH_DIR`` and ``motionstereo evaluate --table1 WORK``.

The first scores one run against the rendered clip it came from. The second reproduces the
published Table 1 in one command: the binocular scene is rendered at SD and HD, reconstructed
by the binocular and the monocular (motion-stereo) pipelines, and for each the baseline, the
x/y/z quantisation (voxel size), the pyramid's bounding box, the share of mismatched pixels
and the accuracy are printed, with the monocular/binocular cloud coincidence.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo.cli_types import int_at_least
from motionstereo.errors import InputError
from motionstereo.evaluate.reconstruction import (
    compare_runs,
    evaluate_models,
    evaluate_run,
    format_report,
)
from motionstereo.reconstruct.tables import format_model_scores
from motionstereo.stereo.result import MISMATCH, OCCLUDED

_log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``evaluate``."""
    parser.add_argument("out", nargs="?", type=Path, help="output folder of a run")
    parser.add_argument("--truth", type=Path, help="the rendered clip folder")
    parser.add_argument("--compare", type=Path, help="another run of the same frames "
                        "(e.g. binocular): report the fraction of coincident points")
    parser.add_argument("--table1", type=Path, metavar="WORK",
                        help="reproduce the published Table 1 in folder WORK")
    parser.add_argument("--frames", type=int_at_least(2), default=14,
                        help="frames per Table 1 clip")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.add_argument("--force", action="store_true", help="score against a truth whose "
                        "clip is not the run's (recorded in evaluation.json)")


def run(args: argparse.Namespace) -> int:
    """Run the sub-command."""
    if args.table1 is not None:
        rows = table1(args.table1, frames=args.frames)
        print(json.dumps(rows, indent=1) if args.json else format_table1(rows))
        return 0
    if args.out is None or args.truth is None:
        raise InputError("give OUT and --truth SYNTH_DIR (or --table1 WORK)")
    result = evaluate_run(args.out, args.truth, force=args.force)
    if args.compare is not None:
        result["coincidence"] = compare_runs(args.out, args.compare)
    if (Path(args.out) / "tracks.json").is_file():
        result["models"] = evaluate_models(args.out, args.truth)
    if args.json:
        print(json.dumps(result, indent=1, default=float))
    else:
        print(format_report(result))
        if "models" in result:
            print(format_model_scores(result["models"]))
        if "coincidence" in result:
            c = result["coincidence"]
            print(f"coincident points at {c['voxel_mm']} mm: {100 * c['mono_in_bino']:.1f} % of "
                  f"this run's, {100 * c['bino_in_mono']:.1f} % of the other's "
                  f"({c['pairs']} frames)")
    return 0


def _mismatch_fraction(out: Path) -> float:
    """Share of object pixels the matcher flagged occluded or mismatched (before filling)."""
    flagged = total = 0
    for path in sorted((out / "validity").glob("*.png")):
        v = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        h = np.load(out / "height_mm" / (path.stem + ".npy"))
        obj = np.nan_to_num(h, nan=0.0) > 5.0
        flagged += int(((v & (int(MISMATCH) | int(OCCLUDED))) > 0)[obj].sum())
        total += int(obj.sum())
    return flagged / total if total else float("nan")


def table1(work: str | Path, *, frames: int = 14) -> list[dict[str, Any]]:
    """Render, reconstruct and score the binocular scene at SD and HD, both modes."""
    # only --table1 runs the pipelines: importing them (numba, scipy) tripled this module's
    # import time (1.3 -> 3.6 s on the loaded 2-core machine); the renderer (Open3D) is the
    # optional ``synth`` extra, which ``evaluate --help`` does not need
    from motionstereo.pipeline.run import make_segmenter_for, run_clip
    from motionstereo.pipeline.run_binocular import run_binocular
    from motionstereo.synth import load_scene, render_clip
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    work = Path(work)
    rows = []
    sizes = {"SD": ([640, 360], 500.0, [320.9, 178.65]), "HD": ([1280, 720], 1000.0,
                                                                [642.3, 357.8])}
    for label, (size, f, pp) in sizes.items():
        clip = work / f"binocular-{label}"
        scene = load_scene("binocular", {"frames": frames, "camera": {
            "image_size": size, "focal_px": [f, f], "principal_point_px": pp}})
        _log.info("[table1] rendering %s into %s", label, clip)
        render_clip(scene, clip, overwrite=False)
        geometry = true_belt_geometry(clip)
        rig = true_rig(clip)
        mono, bino = work / f"mono-{label}", work / f"bino-{label}"
        _log.info("[table1] %s: binocular", label)
        run_binocular(clip / "left.mp4", clip / "right.mp4", rig, geometry, bino)
        _log.info("[table1] %s: monocular", label)
        summary = run_clip(clip / "left.mp4", geometry, mono,
                           segmenter=make_segmenter_for("threshold", geometry))
        coincide = compare_runs(mono, bino, min_height_mm=10.0)
        z_b = geometry.belt_distance_mm
        for mode, out, focal, baseline in (
            ("binocular", bino, rig.focal_px, rig.baseline_mm),
            ("monocular", mono, geometry.focal_px,
             float(np.median(_baselines(mono)))),
        ):
            ev = evaluate_run(out, clip)
            pyramid = ev["objects"].get("1", {})
            rows.append({
                "mode": mode, "resolution": label, "pairs": ev["pairs"],
                "baseline_mm": baseline,
                "xy_quantisation_mm": z_b / focal,
                "z_quantisation_mm": z_b**2 / (focal * baseline),
                "bbox_mm": pyramid.get("bbox_mm"),
                "cloud_to_cad_median_mm": pyramid.get("cloud_to_cad_median_mm"),
                "cloud_to_cad_max_mm": pyramid.get("cloud_to_cad_max_mm"),
                "height_iqr_mm": ev["height_error_objects"]["iqr_mm"],
                "mismatched_pixels": _mismatch_fraction(out),
                "coincident_with_other_mode": coincide["mono_in_bino"] if mode == "monocular"
                else coincide["bino_in_mono"],
                "pairs_per_s": summary["timings_s"]["pairs_per_s"] if mode == "monocular"
                else None,
            })
    (work / "table1.json").write_text(json.dumps(rows, indent=1))
    return rows


def _baselines(out: Path) -> list[float]:
    with open(out / "pairs.csv", newline="") as fh:
        return [float(r["baseline_mm"]) for r in csv.DictReader(fh)] or [float("nan")]


def format_table1(rows: list[dict[str, Any]]) -> str:
    """Table 1 as text (truth: 190 x 190 x 140 mm pyramid)."""
    head = (f"{'mode':<10}{'res':<4}{'B mm':>7}{'x/y mm':>8}{'z mm':>7}"
            f"{'bbox mm (190x190x140)':>26}{'C2CAD med':>10}{'max':>7}{'mismatch':>9}"
            f"{'coincide':>9}")
    lines = [head]
    for r in rows:
        b = r["bbox_mm"]
        box = f"{b[0]:.1f} x {b[1]:.1f} x {b[2]:.1f}" if b else "n/a"
        med = r["cloud_to_cad_median_mm"]
        mx = r["cloud_to_cad_max_mm"]
        lines.append(
            f"{r['mode']:<10}{r['resolution']:<4}{r['baseline_mm']:>7.1f}"
            f"{r['xy_quantisation_mm']:>8.2f}{r['z_quantisation_mm']:>7.2f}{box:>26}"
            f"{(med if med is not None else float('nan')):>10.2f}"
            f"{(mx if mx is not None else float('nan')):>7.2f}"
            f"{100 * r['mismatched_pixels']:>8.1f}%{100 * r['coincident_with_other_mode']:>8.1f}%")
    return "\n".join(lines)
