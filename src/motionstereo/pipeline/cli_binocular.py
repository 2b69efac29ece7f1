"""``motionstereo run-binocular LEFT RIGHT --rig rig.yaml --belt belt.yaml --out OUT``.

The products have the monocular layout (height/depth maps, clouds in the belt frame of the
left camera, objects), on the rectified left grid. ``--time-offset-s`` compensates a right
camera that exposes later than the left one (unsynchronised USB cameras); the belt speed comes
from ``--belt-speed-mm-s`` or is measured on the left clip. The flags become a
:class:`~motionstereo.pipeline.run_binocular.BinocularConfig`, checked before the inputs are
read; ``--segmentation`` picks the segmenter that refines the objects (``run``'s, without
``masks``).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from motionstereo.belt.geometry import check_belt_camera, load_belt
from motionstereo.camera.rig import load_rig
from motionstereo.cli_types import finite_float, int_at_least, positive_float
from motionstereo.log import ProgressReporter
from motionstereo.pipeline.cli import (
    add_clouds_arguments,
    add_png_compression_argument,
    add_products_argument,
    clouds_from_args,
)
from motionstereo.pipeline.run_binocular import SEGMENTATIONS, BinocularConfig, run_binocular
from motionstereo.report import report_after_run
from motionstereo.video.cli_options import add_folder_timing_arguments, folder_timing
from motionstereo.video.interlace import INTERLACE_MODES
from motionstereo.video.source import FolderTiming

_log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``run-binocular``."""
    parser.add_argument("left", help="left video or image folder")
    parser.add_argument("right", help="right video or image folder")
    parser.add_argument("--rig", required=True, help="rig.yaml (from calibrate-rig)")
    parser.add_argument("--belt", required=True,
                        help="belt.yaml of the left camera (belt plane, for heights)")
    parser.add_argument("--allow-other-camera", action="store_true",
                        help="use a belt file made for another camera than the rig's left one "
                        "(a warning instead of an error)")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument("--preset", default="default", help="matcher preset")
    parser.add_argument("--min-height-mm", type=finite_float, default=-15.0)
    parser.add_argument("--max-height-mm", type=finite_float, default=200.0)
    parser.add_argument("--time-offset-s", type=finite_float, default=0.0,
                        help="right exposure minus left exposure, s")
    parser.add_argument("--belt-speed-mm-s", type=positive_float,
                        help="belt speed (for the offset)")
    parser.add_argument("--interlace", default="auto", choices=list(INTERLACE_MODES),
                        help="each clip's fields (auto: told from the belt's motion; an "
                        "interlaced clip's frames are each their first field made whole)")
    parser.add_argument("--stride", type=int_at_least(1), default=1,
                        help="use every k-th frame pair")
    parser.add_argument("--max-pairs", type=int_at_least(1))
    parser.add_argument("--segmentation", default="auto", choices=SEGMENTATIONS,
                        help="segmenter that refines the objects found by their heights, on "
                        "the rectified left frame (auto: the colour threshold segmenter; "
                        "none: the heights alone; masks, which are of aligned monocular "
                        "frames, are not offered)")
    parser.add_argument("--onnx-model", help="ONNX segmentation model (segmentation 'onnx')")
    add_clouds_arguments(parser)
    add_products_argument(parser)
    add_png_compression_argument(parser)
    parser.add_argument("--no-resume", action="store_true", help="redo finished pairs")
    parser.add_argument("--no-report", action="store_true", help="do not write "
                        "OUT/report.html at the end (see `motionstereo report`)")
    parser.add_argument("--workers", type=int_at_least(1),
                        help="threads that match pairs (default: one "
                        "per CPU, at most two); results do not depend on it")
    add_folder_timing_arguments(parser)
    parser.add_argument("--right-timestamps-from-names", metavar="REGEX",
                        help="the right folder's name pattern (default: --timestamps-from-names)")
    parser.add_argument("--right-timestamps-csv",
                        help="the right folder's timestamps CSV (--timestamps-csv is the left's)")


def _right_timing(args: argparse.Namespace) -> FolderTiming:
    """The right folder's timing: the left's ``--fps`` and pattern unless the ``--right-``
    options say otherwise; its own CSV (never the left's)."""
    pattern = args.right_timestamps_from_names or args.timestamps_from_names
    return folder_timing(argparse.Namespace(fps=args.fps, timestamps_from_names=pattern,
                                            timestamps_csv=args.right_timestamps_csv))


def config_from_args(args: argparse.Namespace) -> BinocularConfig:
    """The run's :class:`~motionstereo.pipeline.run_binocular.BinocularConfig` from the
    command line."""
    return BinocularConfig(
        preset=args.preset, min_height_mm=args.min_height_mm, max_height_mm=args.max_height_mm,
        time_offset_s=args.time_offset_s, belt_speed_mm_s=args.belt_speed_mm_s,
        interlace=args.interlace,
        stride=args.stride, max_pairs=args.max_pairs, clouds=clouds_from_args(args),
        products=args.products, png_compression=args.png_compression, workers=args.workers,
        segmentation=args.segmentation,
        onnx_model=args.onnx_model, allow_other_camera=args.allow_other_camera)


def run(args: argparse.Namespace) -> int:
    """Run the sub-command."""
    config = config_from_args(args)  # a bad setting is refused before the inputs are read
    rig = load_rig(args.rig)
    belt = load_belt(args.belt, camera=rig.left)
    # refused here to name the files; allowed, run_binocular records the warning
    check_belt_camera(belt, belt=args.belt, camera=f"the left camera of {args.rig}",
                      allow_other_camera=args.allow_other_camera)
    with ProgressReporter("run-binocular") as progress:
        summary = run_binocular(args.left, args.right, rig, belt, args.out, config=config,
                                progress=progress, timing=folder_timing(args),
                                right_timing=_right_timing(args), resume=not args.no_resume)
    for note in summary.get("notes", []):
        _log.info("note: %s", note)
    for warning in summary.get("warnings", []):
        _log.warning("%s", warning)
    _log.info("%d binocular pair(s), baseline %.2f mm, %.2f pairs/s -> %s", summary["pairs"],
              summary["baseline_mm"], summary["timings_s"]["pairs_per_s"], args.out)
    if not args.no_report:  # a report that cannot be made is one warning, not a failure
        report_after_run(args.out)
    return 0
