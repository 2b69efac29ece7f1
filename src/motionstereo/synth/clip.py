"""Render a scene to a clip on disk with its ground truth (the layout is in the README).

::

    OUT/clip.mp4                     (binocular: left.mp4, right.mp4)
    OUT/camera.yaml                  true intrinsics, OpenCV FileStorage (binocular: also
                                     camera_right.yaml)
    OUT/scene.yaml                   the resolved scene
    OUT/truth/frames.csv             one row per delivered frame
    OUT/truth/belt_track.csv         belt travel and speed every millisecond
    OUT/truth/height_mm/NNNNNN.npy   float32 height above the belt, NaN where no surface
    OUT/truth/depth_mm/NNNNNN.npy    float32 camera-frame Z
    OUT/truth/mask/NNNNNN.png        uint8 ids: 0 belt, 1..254 objects, 255 surroundings
    OUT/truth/objects/               meshes (binary PLY, mm, object frame), objects.json,
                                     poses.csv
    OUT/truth/rig.json               camera pose(s) relative to the belt plane, belt speeds
    OUT/truth/clips.json             the fingerprint of each video rendered
                                     (:func:`~motionstereo.video.fingerprint.clip_fingerprint`):
                                     ``evaluate`` checks a run was made from one of them
    OUT/truth/right/...              the right camera's per-frame truth (binocular)
    OUT/DONE                         written last: a clip without it is incomplete
"""

from __future__ import annotations

import csv
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import open3d as o3d
import yaml

from motionstereo.camera.formats import save_camera
from motionstereo.errors import InputError
from motionstereo.synth import shapes
from motionstereo.synth.renderer import Renderer, camera_pose_from_scene
from motionstereo.video.fingerprint import clip_fingerprint

TIME_BASE = Fraction(1, 90000)


@dataclass(frozen=True)
class Capture:
    """One frame the camera took; ``delivered`` ones reach the file.

    Attributes:
        capture_index: index in the camera's own sequence.
        t_true_s: true start of row 0's exposure.
        frame: index in the delivered clip (-1 if dropped).
        t_recorded_s: the timestamp the recorder wrote.
        dropped_before: captures dropped between the previous delivered frame and this one.
    """

    capture_index: int
    t_true_s: float
    frame: int
    t_recorded_s: float
    dropped_before: int


def plan_captures(scene: dict) -> list[Capture]:
    """Which captures the recorder keeps, and the timestamps it writes for them."""
    frames = int(scene["frames"])
    fps = float(scene["camera"]["fps"])
    rec = scene["recorder"]
    nominal = float(rec["nominal_fps"] or fps)
    p_drop = float(rec["drop_probability"])
    max_burst = max(1, int(rec["max_burst"]))
    rng = np.random.default_rng(int(scene["seed"]) + 31)
    out: list[Capture] = []
    k = 0
    dropped = 0
    while len(out) < frames:
        t_true = k / fps
        drop = len(out) > 0 and dropped < max_burst and rng.random() < p_drop
        if drop:
            dropped += 1
        else:
            j = len(out)
            t_rec = j / nominal if rec["rewrite_timestamps"] else t_true
            out.append(Capture(k, t_true, j, t_rec, dropped))
            dropped = 0
        k += 1
    return out


def render_clip(
    scene: dict,
    out_dir: str | Path,
    *,
    progress: Callable[[int, int], None] | None = None,
    overwrite: bool = True,
) -> Path:
    """Render ``scene`` into ``out_dir`` with full ground truth.

    Args:
        scene: a resolved scene (:func:`~motionstereo.synth.scene.load_scene`).
        out_dir: output folder (created).
        progress: called as ``progress(done, total)`` after each frame.
        overwrite: replace an existing clip; otherwise a complete clip (``DONE`` present)
            is kept and returned unchanged.

    Returns:
        ``out_dir``.
    """
    out = Path(out_dir)
    if (out / "DONE").exists() and not overwrite:
        return out
    if out.exists():
        for name in ("truth", "DONE", "clip.mp4", "left.mp4", "right.mp4"):
            target = out / name
            if target.is_dir():
                shutil.rmtree(target)
            elif target.exists():
                target.unlink()
    truth = out / "truth"
    for sub in ("height_mm", "depth_mm", "mask", "objects"):
        (truth / sub).mkdir(parents=True, exist_ok=True)
    renderer = Renderer(scene)
    binocular = bool(scene.get("binocular"))
    views = ["left", "right"] if binocular else ["left"]
    if binocular:
        for sub in ("height_mm", "depth_mm", "mask"):
            (truth / "right" / sub).mkdir(parents=True, exist_ok=True)
    with open(out / "scene.yaml", "w") as fh:
        yaml.safe_dump(scene, fh, sort_keys=False)
    save_camera(renderer.camera, out / "camera.yaml")
    if binocular:
        save_camera(renderer.camera, out / "camera_right.yaml")
    captures = plan_captures(scene)
    videos = {v: _VideoWriter(out / _video_name(v, binocular), scene, renderer) for v in views}
    offset = {
        "left": 0.0,
        "right": float((scene.get("binocular") or {}).get("right_time_offset_s", 0.0)),
    }
    rows = []
    try:
        for cap in captures:
            for view in views:
                t0 = cap.t_true_s + offset[view]
                image, ft = renderer.render(t0, view=view, frame_index=cap.frame)
                videos[view].write(image, cap.t_recorded_s)
                base = truth if view == "left" else truth / "right"
                name = f"{cap.frame:06d}"
                if scene["truth"]["height"]:
                    np.save(base / "height_mm" / f"{name}.npy", ft.height_mm)
                if scene["truth"]["depth"]:
                    np.save(base / "depth_mm" / f"{name}.npy", ft.depth_mm)
                if scene["truth"]["mask"]:
                    cv2.imwrite(str(base / "mask" / f"{name}.png"), ft.mask)
            rows.append(cap)
            if progress is not None:
                progress(len(rows), len(captures))
    finally:
        for writer in videos.values():
            writer.close()
    _write_frames_csv(truth / "frames.csv", rows, renderer)
    _write_belt_track(truth / "belt_track.csv", rows, renderer)
    _write_objects(truth / "objects", rows, renderer)
    _write_rig(truth / "rig.json", scene, renderer)

    (truth / "clips.json").write_text(json.dumps(
        {name: clip_fingerprint(out / name) for name in sorted(
            _video_name(v, binocular) for v in views)}, indent=1))
    (out / "DONE").write_text("complete\n")
    return out


def _video_name(view: str, binocular: bool) -> str:
    return f"{view}.mp4" if binocular else "clip.mp4"


class _VideoWriter:
    """H.264 (or any PyAV codec) with explicit presentation timestamps."""

    def __init__(self, path: Path, scene: dict, renderer: Renderer) -> None:
        rec = scene["recorder"]
        fps = float(rec["nominal_fps"] or scene["camera"]["fps"])
        self.container = av.open(str(path), "w")
        try:
            rate = Fraction(fps).limit_denominator(1001)
            self.stream = self.container.add_stream(rec["codec"], rate=rate)
        except (ValueError, av.FFmpegError) as exc:
            raise InputError(f"codec {rec['codec']!r} unavailable: {exc}", path) from exc
        self.stream.width = renderer.camera.width
        self.stream.height = renderer.camera.height
        self.stream.pix_fmt = "yuv420p" if rec["codec"] in ("libx264", "h264") else "yuv444p"
        self.stream.time_base = TIME_BASE
        self.stream.codec_context.time_base = TIME_BASE
        if rec["codec"] == "libx264":
            self.stream.options = {"crf": str(int(rec["crf"])), "preset": str(rec["preset"])}
        self._last_pts = -1

    def write(self, image_rgb: np.ndarray, t_s: float) -> None:
        frame = av.VideoFrame.from_ndarray(image_rgb, format="rgb24")
        pts = max(round(t_s / TIME_BASE), self._last_pts + 1)
        self._last_pts = pts
        frame.pts = pts
        frame.time_base = TIME_BASE
        for packet in self.stream.encode(frame):
            self.container.mux(packet)

    def close(self) -> None:
        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()


def _write_frames_csv(path: Path, rows: list[Capture], renderer: Renderer) -> None:
    prof = renderer.profile
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "frame",
                "capture_index",
                "t_true_s",
                "t_recorded_s",
                "dropped_before",
                "belt_mm",
                "belt_mid_mm",
                "speed_mm_s",
                "line_time_s",
                "exposure_s",
            ]
        )
        for c in rows:
            t_mid = c.t_true_s + renderer.exposure_s / 2
            w.writerow(
                [
                    c.frame,
                    c.capture_index,
                    f"{c.t_true_s:.9f}",
                    f"{c.t_recorded_s:.9f}",
                    c.dropped_before,
                    f"{float(prof.travel_mm(c.t_true_s)):.6f}",
                    f"{float(prof.travel_mm(t_mid)):.6f}",
                    f"{float(prof.speed_mm_s(t_mid)):.6f}",
                    f"{renderer.line_time_s:.9e}",
                    f"{renderer.exposure_s:.9e}",
                ]
            )


def _write_belt_track(path: Path, rows: list[Capture], renderer: Renderer) -> None:
    t_end = rows[-1].t_true_s + float(renderer.row_offsets_s()[-2:].max()) + 0.05
    t = np.arange(0.0, t_end, 0.001)
    data = np.column_stack([t, renderer.profile.travel_mm(t), renderer.profile.speed_mm_s(t)])
    np.savetxt(
        path,
        data,
        delimiter=",",
        header="t_s,belt_mm,speed_mm_s",
        comments="",
        fmt=["%.4f", "%.6f", "%.6f"],
    )


def _write_objects(folder: Path, rows: list[Capture], renderer: Renderer) -> None:
    meta = []
    for obj in renderer.objects:
        mesh = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(obj.vertices), o3d.utility.Vector3iVector(obj.triangles)
        )
        name = f"{obj.index:03d}_{obj.kind}.ply"
        o3d.io.write_triangle_mesh(str(folder / name), mesh, write_ascii=False)
        lo, hi = obj.vertices.min(axis=0), obj.vertices.max(axis=0)
        meta.append(
            {
                "id": obj.index,
                "kind": obj.kind,
                "mesh": name,
                "size_mm": [float(x) for x in obj.spec["size_mm"]],
                "position_mm_at_belt_0": [float(x) for x in obj.position_mm],
                "yaw_deg": obj.yaw_deg,
                "bbox_object_frame_mm": [lo.tolist(), hi.tolist()],
                "volume_mm3": shapes.mesh_volume_mm3(obj.vertices, obj.triangles),
            }
        )
    boards = []
    for board in renderer.boards:
        boards.append(
            {
                "id": board.index,
                "inner_corners": list(board.spec["inner_corners"]),
                "square_mm": float(board.spec["square_mm"]),
                "corners_board_mm": board.corners_mm.tolist(),
                "poses": [
                    {
                        "frame": c.frame,
                        "R_world_from_board": board.poses[c.frame][0].tolist(),
                        "t_world_mm": board.poses[c.frame][1].tolist(),
                    }
                    for c in rows
                ],
            }
        )
    doc = {"objects": meta, "boards": boards}
    if hasattr(renderer, "belt_board_corners_mm"):
        spec = renderer.scene["belt"]["chessboard"]
        doc["belt_chessboard"] = {
            "inner_corners": list(spec["inner_corners"]),
            "square_mm": float(spec["square_mm"]),
            "corners_belt_mm_at_belt_0": renderer.belt_board_corners_mm.tolist(),
        }
    if hasattr(renderer, "marker_layout"):
        doc["belt_markers"] = {
            "dictionary": renderer.scene["belt"]["markers"]["dictionary"],
            "markers_belt_mm_at_belt_0": renderer.marker_layout,
        }
    (folder / "objects.json").write_text(json.dumps(doc, indent=1))
    with open(folder / "poses.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "object_id", "x_mm", "y_mm", "z_mm", "yaw_deg"])
        for c in rows:
            t_mid = c.t_true_s + renderer.exposure_s / 2
            s = float(renderer.profile.travel_mm(t_mid))
            for obj in renderer.objects:
                slid = obj.slide_mm_s * t_mid  # its own travel over the belt
                w.writerow(
                    [
                        c.frame,
                        obj.index,
                        f"{obj.position_mm[0] + s + slid[0]:.6f}",
                        f"{obj.position_mm[1] + slid[1]:.6f}",
                        "0.0",
                        obj.yaw_deg,
                    ]
                )


def _write_rig(path: Path, scene: dict, renderer: Renderer) -> None:
    views = {}
    for view in ["left", "right"] if scene.get("binocular") else ["left"]:
        pose = camera_pose_from_scene(scene, view)
        views[view] = {
            "R_world_from_cam": pose.rotation_world_from_cam.tolist(),
            "centre_world_mm": pose.centre_world_mm.tolist(),
            "R_cam_from_world": pose.rotation_cam_from_world.tolist(),
            "t_cam_from_world_mm": pose.translation_cam_from_world_mm.tolist(),
            "belt_distance_mm": float(pose.centre_world_mm[2]),
        }
    left = camera_pose_from_scene(scene, "left")
    belt_dir_cam = left.rotation_cam_from_world @ np.array([1.0, 0.0, 0.0])
    doc = {
        "frames": "world = belt plane frame: x along travel, y across, z up, mm; a belt-fixed "
        "point p is at p + (belt_mm, 0, 0) in the world frame",
        "cameras": views,
        "belt_distance_mm": float(left.centre_world_mm[2]),
        "belt_direction_world": [1.0, 0.0, 0.0],
        "belt_direction_cam": belt_dir_cam.tolist(),
        "belt_width_mm": float(scene["belt"]["width_mm"]),
        "belt_speed": scene["belt"]["speed"],
        "fps_true": float(scene["camera"]["fps"]),
        "frame_interval_true_s": 1.0 / float(scene["camera"]["fps"]),
        "nominal_fps": float(scene["recorder"]["nominal_fps"] or scene["camera"]["fps"]),
        "line_time_s": renderer.line_time_s,
        "exposure_s": renderer.exposure_s,
        "interlace": renderer.interlace,
        "row_time_rule": "row r of frame k shows the belt at t_true_s(k) + r * line_time_s + "
        "exposure_s / 2, plus 0.5 / fps_true for the second field's rows when interlaced "
        "(belt_track.csv gives belt_mm at any time)",
        "ground_sample_mm_per_px_at_belt": renderer._gsd_mm,
    }
    if scene.get("binocular"):
        R_l = left.rotation_cam_from_world
        right = camera_pose_from_scene(scene, "right")
        R_r = right.rotation_cam_from_world
        R = R_r @ R_l.T
        T = right.translation_cam_from_world_mm - R @ left.translation_cam_from_world_mm
        doc["stereo"] = {
            "R": R.tolist(),
            "T_mm": T.tolist(),
            "baseline_mm": float(np.linalg.norm(T)),
            "right_time_offset_s": float(scene["binocular"].get("right_time_offset_s", 0.0)),
        }
    path.write_text(json.dumps(doc, indent=1))
