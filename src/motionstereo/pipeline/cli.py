"""``motionstereo run [CLIP --camera camera.yaml --belt belt.yaml] --out OUT``.

Without a clip, the built-in default runs: the renderer's ``lab`` clip (the published
reference rig) is rendered into ``OUT/input`` with its exact calibration, reconstructed, and
scored against its ground truth.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from motionstereo.cli_types import (
    finite_float,
    int_at_least,
    int_between,
    non_negative_float,
    positive_float,
)
from motionstereo.errors import InputError
from motionstereo.io.product_list import PRODUCTS
from motionstereo.log import ProgressReporter
from motionstereo.reconstruct.tables import format_model_scores, format_tracks
from motionstereo.video.cli_options import add_folder_timing_arguments, folder_timing
from motionstereo.video.interlace import INTERLACE_MODES

_log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``run``."""
    parser.add_argument("clip", nargs="?", help="video file or image folder (default: render "
                        "the built-in lab clip)")
    parser.add_argument("--camera", help="camera.yaml (OpenCV FileStorage)")
    parser.add_argument("--belt", help="belt.yaml (from calibrate-belt)")
    parser.add_argument("--allow-other-camera", action="store_true",
                        help="use a belt file made for another camera than --camera")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument("--preset", default="motion", help="matcher preset (default: motion)")
    parser.add_argument("--baseline-mm", type=positive_float, default=62.0, help="target baseline")
    parser.add_argument("--target-disparity-px", type=positive_float,
                        help="target baseline as a belt disparity, aligned px (wins over "
                        "--baseline-mm; use ~130 for a camera >1 m above the belt)")
    parser.add_argument("--belt-contact", default="auto", choices=["auto", "always", "off"],
                        help="rescale baselines so objects rest on the belt (auto: when the "
                        "travel was measured on the objects, i.e. a belt without texture)")
    parser.add_argument("--min-height-mm", type=finite_float, default=-15.0)
    parser.add_argument("--max-height-mm", type=finite_float, default=200.0)
    parser.add_argument("--segmentation", default="auto",
                        choices=["auto", "threshold", "belt-model", "masks", "onnx", "none"],
                        help="segmenter that refines the objects (auto: the colour threshold "
                        "segmenter with --foreground auto)")
    parser.add_argument("--foreground", default="auto", choices=["auto", "geometry", "colour"],
                        help="how objects are found: geometry = what stands above the belt "
                        "(unpainted match, the segmenter only refines outlines), colour = the "
                        "segmenter's mask with the belt painted where it also moves like the "
                        "belt; auto (default) = geometry wherever the belt shows texture")
    parser.add_argument("--masks", help="folder of masks NNNNNN.png (segmentation 'masks')")
    parser.add_argument("--onnx-model", help="ONNX segmentation model (segmentation 'onnx')")
    parser.add_argument("--markers", metavar="DICT", default="auto",
                        help="ArUco dictionary of belt markers, e.g. DICT_4X4_100; auto "
                        "(default): looked for in the first frames and every 30th; none: "
                        "no markers")
    parser.add_argument("--line-time-s", type=non_negative_float, help="rolling-shutter line time")
    parser.add_argument("--interlace", default="auto", choices=list(INTERLACE_MODES),
                        help="the video's fields (auto, default: told from the belt's motion "
                        "between each frame's two fields; an interlaced frame is made whole "
                        "at its first field's instant)")
    parser.add_argument("--max-pairs", type=int_at_least(1), help="stop after this many pairs")
    parser.add_argument("--pair-stride", type=int_at_least(1), default=1,
                        help="keep every k-th pair")
    add_clouds_arguments(parser)
    add_products_argument(parser)
    add_png_compression_argument(parser)
    parser.add_argument("--no-resume", action="store_true", help="redo finished pairs")
    parser.add_argument("--workers", type=int_at_least(1),
                        help="threads that match pairs (default: one "
                        "per CPU, at most 2; 1 runs everything in one thread)")
    parser.add_argument("--no-models", action="store_true", help="do not fuse per-object "
                        "models and views at the end (see `motionstereo models`)")
    parser.add_argument("--no-report", action="store_true", help="do not write "
                        "OUT/report.html at the end (see `motionstereo report`)")
    parser.add_argument("--truth", type=Path, help="rendered clip folder: evaluate against it")
    parser.add_argument("--preset-scene", default="lab", help="scene rendered when no clip is "
                        "given (default: lab)")
    parser.add_argument("--frames", type=int_at_least(2),
                        help="frames of the rendered default clip")
    add_folder_timing_arguments(parser)


def add_clouds_arguments(parser: argparse.ArgumentParser) -> None:
    """``--clouds all|objects|none`` and its older spelling ``--no-clouds`` (``run`` and
    ``run-binocular``)."""
    parser.add_argument("--clouds", choices=["all", "objects", "none"],
                        help="what each pair's PLY cloud holds: all = every valid point "
                        "(default), objects = the objects' points and the belt within 5 mm of "
                        "them (a fraction of the size), none = no clouds")
    parser.add_argument("--no-clouds", action="store_true", help="the same as --clouds none")


def add_products_argument(parser: argparse.ArgumentParser) -> None:
    """``--products heights,depth,...``: the per-pair products written (``run`` and
    ``run-binocular``)."""
    parser.add_argument("--products", metavar="LIST",
                        help="per-pair products to write, comma-separated, of "
                        f"{','.join(PRODUCTS)} (default: all; summary.json lists those "
                        "written; the models need heights,foreground,colour,confidence)")


def add_png_compression_argument(parser: argparse.ArgumentParser) -> None:
    """``--png-compression 0-9``: the product PNGs' zlib level (``run`` and
    ``run-binocular``)."""
    parser.add_argument("--png-compression", metavar="LEVEL", type=int_between(0, 9),
                        help="zlib level of the product PNGs, 0-9: 0 stores them (fastest, "
                        "largest), 1 is fast, 9 smallest; the pixels are the same at every "
                        "level (default: the colour frame stored, the maps at 1)")


def clouds_from_args(args: argparse.Namespace) -> str:
    """The cloud mode ``--clouds`` / ``--no-clouds`` ask for (default ``all``)."""
    if args.no_clouds:
        if args.clouds not in (None, "none"):
            raise InputError(f"--no-clouds contradicts --clouds {args.clouds}")
        return "none"
    return args.clouds or "all"


def run(args: argparse.Namespace) -> int:
    """Run the pipeline (and the evaluation when the truth is known): the command line over
    :func:`motionstereo.reconstruct`."""
    from motionstereo.api import reconstruct
    from motionstereo.io.product_list import MODELS_NEED, require_products, resolve_products
    from motionstereo.pipeline.run import load_inputs

    out: Path = args.out
    clouds = clouds_from_args(args)  # checked before a default clip is rendered
    products = resolve_products(args.products, clouds)
    if not args.no_models:
        require_products(out, MODELS_NEED, stage="the models stage", written=products,
                         hint=" or pass --no-models")
    truth = args.truth
    line_time_s = args.line_time_s
    timing = folder_timing(args)
    if args.clip is None:
        clip, geometry, truth, inputs = _default_input(out, args.preset_scene, args.frames)
        if line_time_s is None:  # the exact calibration includes the sensor's line time
            rig = json.loads((truth / "truth" / "rig.json").read_text())
            line_time_s = float(rig.get("line_time_s") or 0.0) or None
    else:
        if not args.camera or not args.belt:
            raise InputError("a clip needs --camera and --belt")
        # loaded here, so that a belt for another camera is refused naming the option
        geometry = load_inputs(args.camera, args.belt,
                               allow_other_camera=args.allow_other_camera)
        clip = args.clip
        inputs = {"clip": str(clip), "camera": str(args.camera), "belt": str(args.belt)}
    models = not args.no_models
    _log.info("motionstereo run: %s -> %s", clip, out)
    with ProgressReporter("run") as progress:
        rec = reconstruct(
            clip, camera=geometry.camera, belt=geometry, out=out, models=models,
            segmentation=args.segmentation, progress=progress, masks=args.masks,
            onnx_model=args.onnx_model, fps=timing.fps,
            timestamps_from_names=timing.timestamps_from_names,
            timestamps_csv=timing.timestamps_csv, workers=args.workers,
            resume=not args.no_resume, allow_other_camera=True,  # checked above
            report=not args.no_report and truth is None, inputs=inputs,
            baseline_mm=args.baseline_mm, preset=args.preset,
            min_height_mm=args.min_height_mm, max_height_mm=args.max_height_mm,
            markers=args.markers,
            line_time_s=line_time_s, max_pairs=args.max_pairs,
            pair_stride=args.pair_stride, clouds=clouds, products=args.products,
            png_compression=args.png_compression,
            target_disparity_px=args.target_disparity_px, belt_contact=args.belt_contact,
            foreground=args.foreground, interlace=args.interlace)
    summary = rec.summary
    t = summary["timings_s"]
    print(f"{summary['pairs']} pair(s) from {summary['frames']} frames "
          f"(baseline {summary['target_baseline_mm']:.1f} mm, "
          f"{summary['dropped_frames']} dropped frame(s)); "
          f"{t['per_frame'] * 1e3:.0f} ms/frame, {t['pairs_per_s']:.2f} pairs/s end to end "
          f"-> {out}")
    for note in summary["notes"]:
        print(f"note: {note}")
    for warning in summary["warnings"]:
        _log.warning("%s", warning)
    if rec.models_stage is not None:
        print(format_tracks(rec.models_stage["tracks"], skipped=rec.models_stage["skipped"],
                            out=out))
    if truth is not None and summary["pairs"]:
        from motionstereo.evaluate.reconstruction import evaluate_run, format_report

        result = evaluate_run(out, truth)
        print("accuracy against the ground truth:")
        print(format_report(result))
        if models:
            from motionstereo.evaluate.reconstruction import evaluate_models

            print(format_model_scores(evaluate_models(out, truth)))
    if truth is not None and not args.no_report:  # after the scores, which it shows
        from motionstereo.report import report_after_run

        report_after_run(out)
    return 0


def _default_input(out: Path, scene_name: str, frames: int | None):
    """Render (or reuse) the default clip with its exact calibration."""
    from motionstereo.belt.geometry import save_belt
    from motionstereo.synth import load_scene, render_clip
    from motionstereo.synth.truth import true_belt_geometry

    clip_dir = out / "input"
    overrides = {"frames": frames} if frames else {}
    scene = load_scene(scene_name, overrides)
    done = clip_dir / "DONE"
    same = (clip_dir / "scene.yaml").exists() and done.exists() and json.dumps(
        _read_yaml(clip_dir / "scene.yaml"), sort_keys=True) == json.dumps(scene, sort_keys=True)
    if not same:
        _log.info("rendering the built-in '%s' clip into %s", scene_name, clip_dir)
        with ProgressReporter("render") as progress:
            render_clip(scene, clip_dir,
                        progress=lambda done, total: progress("frames", done, total))
    geometry = true_belt_geometry(clip_dir)
    save_belt(geometry, clip_dir / "belt.yaml")
    inputs = {"clip": str(clip_dir / "clip.mp4"), "camera": str(clip_dir / "camera.yaml"),
              "belt": str(clip_dir / "belt.yaml"), "note": "exact calibration of the render"}
    return clip_dir / "clip.mp4", geometry, clip_dir, inputs


def _read_yaml(path: Path) -> dict:
    import yaml

    return yaml.safe_load(path.read_text())
