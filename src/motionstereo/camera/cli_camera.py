"""``motionstereo calibrate-camera``: intrinsics from a chessboard or ChArUco board.

Example::

    motionstereo calibrate-camera shots/ --board 9x6 --square-mm 25 --out camera.yaml
    motionstereo calibrate-camera board.mp4 --board 9x6 --square-mm 25 --fisheye --out cam.yaml
    motionstereo calibrate-camera shots/ --charuco --board 5x7 --square-mm 40 --marker-mm 20 \\
        --out camera.yaml
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2

from motionstereo.camera.calibrate import (
    BoardSpec,
    OutlierRule,
    calibrate_camera,
    parse_board_size,
)
from motionstereo.camera.formats import camera_to_dict, save_camera
from motionstereo.cli_types import int_at_least, positive_float


def add_board_arguments(parser: argparse.ArgumentParser) -> None:
    """Board options shared by the calibration commands."""
    g = parser.add_argument_group("board")
    g.add_argument(
        "--board",
        required=True,
        help="chessboard inner corners (9x6) or ChArUco squares (5x7 with --charuco)",
    )
    g.add_argument("--square-mm", type=positive_float, required=True, help="square side, mm")
    g.add_argument("--charuco", action="store_true", help="the board is a ChArUco board")
    g.add_argument("--marker-mm", type=positive_float, help="ChArUco marker side, mm")
    g.add_argument("--dictionary", default="DICT_6X6_250", help="ChArUco ArUco dictionary")
    g.add_argument("--legacy-charuco", action="store_true", help="ChArUco legacy pattern")


def board_from_args(args: argparse.Namespace) -> BoardSpec:
    """The :class:`BoardSpec` the board options describe."""
    cols, rows = parse_board_size(args.board)
    return BoardSpec(
        cols,
        rows,
        float(args.square_mm),
        "charuco" if args.charuco else "chessboard",
        marker_mm=args.marker_mm,
        dictionary=args.dictionary,
        legacy=args.legacy_charuco,
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument("input", help="folder of images, glob pattern, or video file")
    add_board_arguments(parser)
    parser.add_argument("--pattern", help="glob inside the folder, e.g. 'left*.jpg'")
    parser.add_argument("--fisheye", action="store_true", help="fisheye (equidistant) lens model")
    parser.add_argument("--max-views", type=int_at_least(3), default=40,
                        help="views kept from a video")
    parser.add_argument("--fix-aspect-ratio", action="store_true", help="fx/fy fixed at 1")
    parser.add_argument("--zero-tangent", action="store_true", help="p1 = p2 = 0")
    parser.add_argument("--fix-k3", action="store_true", help="k3 = 0")
    parser.add_argument("--rational", action="store_true", help="8-coefficient rational model")
    parser.add_argument(
        "--outlier-factor",
        type=positive_float,
        default=4.0,
        help="reject views above this multiple of the median view RMS ...",
    )
    parser.add_argument(
        "--outlier-floor-px", type=positive_float, default=1.5, help="... and above this RMS, px"
    )
    parser.add_argument("--out", required=True, help="camera file (.yaml/.xml/.json)")
    parser.add_argument("--report", help="also write the report as JSON here")
    parser.add_argument("--coverage-png", help="write the coverage figure (PNG) here")


def run(args: argparse.Namespace) -> int:
    """Calibrate, print the report, write the camera file."""
    board = board_from_args(args)
    result = calibrate_camera(
        args.input,
        board,
        model="fisheye" if args.fisheye else "pinhole",
        max_views=args.max_views,
        pattern=args.pattern,
        fix_aspect_ratio=args.fix_aspect_ratio,
        zero_tangent=args.zero_tangent,
        fix_k3=args.fix_k3,
        rational=args.rational,
        outliers=OutlierRule(args.outlier_factor, args.outlier_floor_px),
    )
    print(
        f"searched {result.frames_searched} frames, board found in "
        f"{len(result.views) + len(result.rejected)}"
    )
    print(result.report())
    out = save_camera(result.camera, args.out)
    print(f"wrote {out}")
    if args.coverage_png:
        Path(args.coverage_png).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(args.coverage_png, result.coverage_image())
        print(f"wrote {args.coverage_png}")
    if args.report:
        doc = {
            "camera": camera_to_dict(result.camera),
            "per_view_rms_px": {
                v.name: float(e) for v, e in zip(result.views, result.per_view_rms_px, strict=True)
            },
            "rejected": [{"view": n, "rms_px": e} for n, e in result.rejected],
            "coverage": result.coverage,
            "corners_reached": result.corners_reached,
            "warnings": result.warnings,
        }
        Path(args.report).write_text(json.dumps(doc, indent=2) + "\n")
    return 0
