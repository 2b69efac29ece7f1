"""Read a rendered clip's ground truth, and express it in the pipeline's terms.

The exact belt geometry follows from ``truth/rig.json``: the belt plane's normal and the
travel direction in the camera frame and the camera's height above the plane.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.estimate import largest_rectangle
from motionstereo.belt.geometry import geometry_from_plane
from motionstereo.camera.formats import load_camera
from motionstereo.camera.rig import StereoRig, rectified_rig
from motionstereo.errors import InputError


@dataclass(frozen=True)
class ClipTruth:
    """Ground truth of a rendered clip.

    Attributes:
        folder: the clip folder.
        frames: ``frames.csv`` as columns (``frame``, ``t_true_s``, ``belt_mm``, ...).
        rig: ``rig.json``.
        objects: ``objects/objects.json``.
    """

    folder: Path
    frames: dict[str, np.ndarray]
    rig: dict
    objects: dict

    def height_mm(self, frame: int, view: str = "left") -> np.ndarray:
        """True height map of a delivered frame (raw distorted image grid)."""
        return self._load(frame, view, "height_mm")

    def depth_mm(self, frame: int, view: str = "left") -> np.ndarray:
        """True camera-frame depth of a delivered frame."""
        return self._load(frame, view, "depth_mm")

    def _load(self, frame: int, view: str, kind: str) -> np.ndarray:
        path = self._truth_dir(view) / kind / f"{frame:06d}.npy"
        if not path.is_file():
            count = len(self.frames.get("frame", ()))
            raise InputError(f"the truth has no frame {frame} (it has {count} frames): a "
                             "truth shorter than the run", path)
        return np.load(path)

    def mask(self, frame: int, view: str = "left") -> np.ndarray:
        """Instance mask of a delivered frame (0 belt, 1..254 objects, 255 surroundings)."""
        path = self._truth_dir(view) / "mask" / f"{frame:06d}.png"
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise InputError("missing truth mask", path)
        return img

    def belt_mm(self, frame: int) -> float:
        """Belt travel at the start of a frame's exposure."""
        return float(self.frames["belt_mm"][frame])

    def belt_mm_at_row(self, frame: int, row: float) -> float:
        """Belt travel (mm) when sensor row ``row`` of a delivered frame is half exposed: the
        frame's true start, half the exposure and ``row`` line times later, interpolated in
        ``belt_track.csv`` (the travel a pipeline measures at that row); an interlaced
        camera's second field half a frame interval later."""
        track_path = self.folder / "truth" / "belt_track.csv"
        if not track_path.is_file():
            raise InputError("missing truth/belt_track.csv", self.folder)
        track = np.genfromtxt(track_path, delimiter=",", names=True)
        when = (float(self.frames["t_true_s"][frame]) + float(self.rig["exposure_s"]) / 2
                + row * float(self.rig["line_time_s"]))
        interlace = self.rig.get("interlace")
        if interlace is not None:  # the second field's rows half a frame interval later
            second = round(row) % 2 == (1 if interlace == "top-first" else 0)
            when += 0.5 / float(self.rig["fps_true"]) if second else 0.0
        return float(np.interp(when, track["t_s"], track["belt_mm"]))

    def _truth_dir(self, view: str) -> Path:
        return self.folder / "truth" if view == "left" else self.folder / "truth" / view


def load_truth(folder: str | Path) -> ClipTruth:
    """Read ``truth/`` of a clip written by :func:`~motionstereo.synth.clip.render_clip`."""
    folder = Path(folder)
    truth = folder / "truth"
    for name in ("frames.csv", "rig.json", "objects/objects.json"):
        if not (truth / name).is_file():
            raise InputError(f"not a rendered clip: missing truth/{name}", folder)
    frames_csv = truth / "frames.csv"
    try:
        with open(frames_csv, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"not a readable CSV ({exc})", frames_csv) from exc
    if not rows or "frame" not in rows[0]:
        raise InputError("no frames (or no 'frame' column)", frames_csv)
    frames = {}
    for key in rows[0]:
        try:
            frames[key] = np.array([float(r[key]) for r in rows])
        except (TypeError, ValueError) as exc:  # a short or long row, a word
            raise InputError(f"column {key!r}: not a number in every row ({exc})",
                             frames_csv) from exc
    index = frames["frame"]
    if not (np.all((index >= 0) & (index < 2**31)) and np.all(index == np.round(index))):
        raise InputError("column 'frame' must hold frame numbers", frames_csv)
    frames["frame"] = index.astype(int)
    rig, objects = (_read_json_object(truth / name) for name in ("rig.json",
                                                                "objects/objects.json"))
    return ClipTruth(folder, frames, rig, objects)


def _read_json_object(path: Path) -> dict:
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise InputError(f"not valid JSON ({exc})", path) from exc
    if not isinstance(data, dict):
        raise InputError("expected a JSON object", path)
    return data


def true_rig(folder: str | Path) -> StereoRig:
    """The exact rectified rig of a rendered binocular clip (from ``truth/rig.json``).

    Raises:
        InputError: ``folder`` is not a binocular clip (no stereo section in its truth).
    """
    folder = Path(folder)
    truth = load_truth(folder)
    if "stereo" not in truth.rig:
        raise InputError("not a binocular clip (no stereo section in truth/rig.json)", folder)
    st = truth.rig["stereo"]
    left = load_camera(folder / "camera.yaml")
    right = load_camera(folder / "camera_right.yaml")
    return rectified_rig(left, right, np.asarray(st["R"]), np.asarray(st["T_mm"]))


def true_belt_geometry(folder: str | Path, *, view: str = "left", margin_mm: float = 15.0):
    """The exact :class:`~motionstereo.belt.geometry.BeltGeometry` of a rendered clip.

    The ROI is the part of the aligned image that sees the belt (inset by ``margin_mm`` from
    the belt edges) and lies inside the raw frame.
    """
    folder = Path(folder)
    tr = load_truth(folder)
    camera = load_camera(folder / ("camera.yaml" if view == "left" else "camera_right.yaml"))
    cam = tr.rig["cameras"][view]
    R_cw = np.asarray(cam["R_cam_from_world"], float)
    normal = R_cw @ np.array([0.0, 0.0, -1.0])
    direction = R_cw @ np.array([1.0, 0.0, 0.0])
    distance = float(cam["belt_distance_mm"])
    geom = geometry_from_plane(camera, normal, distance, direction,
                               camera_path=str(folder / "camera.yaml"))
    aligner = FrameAligner(geom)
    # aligned rows whose belt-frame y lies on the belt, columns inside the raw frame
    half = tr.rig["belt_width_mm"] / 2 - margin_mm
    H = geom.aligned_size[1]
    centre_y = float(np.asarray(cam["centre_world_mm"])[1])
    v = np.arange(H, dtype=float)
    belt_y = -geom.aligned_to_belt_mm(np.column_stack([np.zeros(H), v]))[:, 1] + centre_y
    # belt y = -(virtual Y) + camera y (the virtual Y axis points against the belt y axis)
    rows_on_belt = np.abs(belt_y) <= half
    inside = aligner.valid_mask & rows_on_belt[:, None]
    x, y, w, h = largest_rectangle(inside)
    return _with_roi(geom, (x, y, w, h))


def _with_roi(geom, roi):
    return replace(geom, roi=tuple(int(v) for v in roi))
