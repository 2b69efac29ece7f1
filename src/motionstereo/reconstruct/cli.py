"""``motionstereo models OUT``: fused 3D models, track measurements and new views per object."""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

from motionstereo.cli_types import int_at_least, positive_float
from motionstereo.errors import InputError
from motionstereo.log import ProgressReporter
from motionstereo.reconstruct.tables import format_model_scores, format_tracks

_log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``models``."""
    parser.add_argument("out", type=Path, help="output folder of a finished `motionstereo run`")
    parser.add_argument("--voxel-mm", type=positive_float, default=1.0, help="fusion voxel (mm)")
    parser.add_argument("--min-views", type=int_at_least(1), default=3,
                        help="pairs that must confirm a point (default 3)")
    parser.add_argument("--support-mm", type=positive_float, default=4.0,
                        help="radius within which another pair confirms a point (mm)")
    parser.add_argument("--with-filled", action="store_true",
                        help="also fuse pixels the matcher interpolated")
    parser.add_argument("--azimuths-deg", default="0,45,90,135,180,225,270,315",
                        help="view directions about the vertical, from the travel direction")
    parser.add_argument("--elevations-deg", default="45,70",
                        help="view elevations above the belt (90 = from above)")
    parser.add_argument("--view-size-px", type=int_at_least(16), default=320,
                        help="view width and height")
    parser.add_argument("--no-views", action="store_true", help="do not render views")
    parser.add_argument("--truth", type=Path, help="rendered clip folder: score the models")
    parser.add_argument("--force", action="store_true", help="redo finished work")
    parser.add_argument("--no-report", action="store_true", help="do not write "
                        "OUT/report.html again with the models (see `motionstereo report`)")


def _angles(text: str, option: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError as exc:
        raise InputError(f"expected comma-separated degrees, got {text!r}", option) from exc
    if not values:
        raise InputError("give at least one angle", option)
    bad = [v for v in values if not math.isfinite(v)]
    if bad:
        raise InputError(f"angles must be finite numbers of degrees, got {bad[0]}", option)
    return values


def run(args: argparse.Namespace) -> int:
    """Run the sub-command."""
    from motionstereo.reconstruct.model_files import build_object_models

    with ProgressReporter("models") as progress:
        result = build_object_models(
            args.out, voxel_mm=args.voxel_mm, min_views=args.min_views,
            support_mm=args.support_mm, measured_only=not args.with_filled,
            render=not args.no_views, azimuths_deg=_angles(args.azimuths_deg, "--azimuths-deg"),
            elevations_deg=_angles(args.elevations_deg, "--elevations-deg"),
            view_size_px=args.view_size_px, force=args.force, progress=progress)
    print(format_tracks(result["tracks"], skipped=result["skipped"], out=args.out))
    for note in result.get("notes", []):
        _log.info("note: %s", note)
    if args.truth is not None:
        from motionstereo.evaluate.reconstruction import evaluate_models

        print(format_model_scores(evaluate_models(args.out, args.truth)))
    if not args.no_report:  # a report that cannot be made is one warning, not a failure
        from motionstereo.report import report_after_run

        report_after_run(args.out)
    return 0
