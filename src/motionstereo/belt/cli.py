"""``motionstereo calibrate-belt``: belt homography, scale, distance and ROI.

From a clip of a chessboard lying flat on the moving belt::

    motionstereo calibrate-belt board_on_belt.mp4 --camera camera.yaml --board 9x6 \\
        --square-mm 25 --out belt.yaml

From four belt corners clicked in a frame and the belt width (``c0 -> c1`` along one edge in
the direction of travel, ``c2`` across from ``c1``, ``c3`` across from ``c0``)::

    motionstereo calibrate-belt --camera camera.yaml --corners 102,80,1180,95,1175,700,98,690 \\
        --belt-width-mm 600 --out belt.yaml
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.estimate import estimate_from_board_clip
from motionstereo.belt.geometry import (
    corners_from_text,
    geometry_from_belt_corners,
    roi_from_corners,
    save_belt,
)
from motionstereo.camera.calibrate import BoardSpec, parse_board_size
from motionstereo.camera.formats import load_camera
from motionstereo.camera.media import is_video, iter_video_gray, list_images, read_gray
from motionstereo.errors import InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument("clip", nargs="?", help="video or image folder of the board on the belt")
    parser.add_argument("--camera", required=True, help="camera file (calibrate-camera output)")
    parser.add_argument("--board", help="chessboard inner corners, e.g. 9x6")
    parser.add_argument("--square-mm", type=float, help="chessboard square side, mm")
    parser.add_argument(
        "--board-thickness-mm",
        type=float,
        default=0.0,
        help="height of the board's surface above the belt, mm",
    )
    parser.add_argument("--corners", help="four belt corners in a raw frame: x0,y0,...,x3,y3")
    parser.add_argument("--belt-width-mm", type=float, help="belt width (with --corners), mm")
    parser.add_argument(
        "--px-per-mm",
        type=float,
        help="aligned scale (default: focal length / belt distance, the camera's own resolution)",
    )
    parser.add_argument("--roi", help="ROI in the aligned image: x,y,w,h")
    parser.add_argument("--roi-corners", help="ROI as four raw-image corners: x0,y0,...,x3,y3")
    parser.add_argument("--max-frames", type=int, default=120, help="frames searched")
    parser.add_argument(
        "--embed-camera",
        action="store_true",
        help="embed the camera in belt.yaml instead of referring to the file",
    )
    parser.add_argument("--preview", help="write an aligned frame of the clip (PNG) here")
    parser.add_argument("--out", required=True, help="belt file (.yaml)")


def _first_frame(clip: str):
    if is_video(clip):
        for _, g in iter_video_gray(clip):
            return g
    return read_gray(list_images(clip)[0])


def run(args: argparse.Namespace) -> int:
    """Estimate the belt geometry, print a summary, write ``belt.yaml``."""
    camera = load_camera(args.camera)
    roi = None
    if args.roi:
        vals = [round(float(v)) for v in args.roi.split(",")]
        if len(vals) != 4:
            raise InputError("need x,y,w,h", "--roi")
        roi = tuple(vals)
    if args.corners:
        if not args.belt_width_mm:
            raise InputError("--corners needs --belt-width-mm", "--belt-width-mm")
        geo = geometry_from_belt_corners(
            camera,
            corners_from_text(args.corners),
            args.belt_width_mm,
            px_per_mm=args.px_per_mm,
            camera_path=args.camera,
        )
        if roi is not None:
            geo.roi = roi
        elif args.roi_corners:
            geo.roi = roi_from_corners(geo, corners_from_text(args.roi_corners))
        print(
            f"rectangle {geo.extra['rectangle_length_mm']:.1f} x {args.belt_width_mm:.1f} mm, "
            f"axes {geo.extra['orthogonality_deg']:.2f} deg from perpendicular"
        )
    else:
        if not args.clip or not args.board or not args.square_mm:
            raise InputError("give CLIP with --board and --square-mm, or --corners", "arguments")
        cols, rows = parse_board_size(args.board)
        geo = estimate_from_board_clip(
            args.clip,
            camera,
            BoardSpec(cols, rows, args.square_mm),
            max_frames=args.max_frames,
            camera_path=args.camera,
            px_per_mm=args.px_per_mm,
            board_thickness_mm=args.board_thickness_mm,
            roi=roi,
            roi_corners=corners_from_text(args.roi_corners) if args.roi_corners else None,
        )
        e = geo.extra
        print(
            f"board in {e['n_views']} frames, travel {e['travel_mm']:.1f} mm, "
            f"bundle RMS {e['bundle_rms_px']:.3f} px, plane RMS {e['plane_rms_mm']:.3f} mm"
        )
        print(
            f"corner tracks in the aligned image: row RMS {e['track_residual_px']:.4f} px, "
            f"slope {e['track_slope_px_per_px']:.2e}"
        )
    print(
        f"belt distance Z_b {geo.belt_distance_mm:.2f} mm  px_per_mm {geo.px_per_mm:.5f}  "
        f"aligned {geo.aligned_width}x{geo.aligned_height}  roi {geo.roi}"
    )
    if args.embed_camera:
        geo = geo.with_camera_path(None)
    out = save_belt(geo, args.out)
    print(f"wrote {out}")
    if args.preview and args.clip:
        aligned = FrameAligner(geo).align(_first_frame(args.clip))
        x, y, w, h = geo.roi
        color = cv2.cvtColor(aligned, cv2.COLOR_GRAY2BGR)
        cv2.rectangle(color, (x, y), (x + w - 1, y + h - 1), (0, 0, 255), 2)
        Path(args.preview).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(args.preview, color)
        print(f"wrote {args.preview}")
    return 0
