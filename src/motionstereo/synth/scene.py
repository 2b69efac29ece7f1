"""Scene descriptions for the renderer: YAML files, built-in presets, defaults, validation.

A scene is a nested dictionary. :data:`DEFAULTS` lists every key with its default; a preset
or user file overrides any subset, and an unknown key is an error (a typo must never be
silently ignored). Units are in the key names (``_mm``, ``_s``, ``_deg``, ``_px``).

Frames: the belt frame has its origin on the belt plane, x along travel, y across, z up. At
belt travel ``s`` a belt-fixed point ``p`` is at ``p + (s, 0, 0)`` in the world frame; the
camera is fixed in the world frame.
"""

from __future__ import annotations

import copy
import math
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from motionstereo.errors import InputError

DEFAULTS: dict[str, Any] = {
    "name": "custom",
    "description": "",
    "seed": 0,
    "frames": 48,
    "camera": {
        "model": "pinhole",
        "image_size": [1280, 720],
        "focal_px": [1000.0, 1000.0],
        "principal_point_px": None,  # default: image centre
        "distortion": [0.0, 0.0, 0.0, 0.0, 0.0],
        "height_mm": 750.0,
        "position_mm": [0.0, 0.0],
        "belt_direction_deg": 0.0,
        "tilt_deg": [0.0, 0.0],
        "fps": 30.0,
        "exposure_s": 0.001,
        "line_time_s": 0.0,
        # an interlaced camera (analogue CCTV): "top-first" or "bottom-first", the second
        # field exposed half a frame interval after the first
        "interlace": None,
        "motion_blur_samples": 1,
        "supersample": 1,
        # a lens out of focus (or spray on the housing): each frame spread by a Gaussian of
        # this sigma, px, before the sensor's noise (0: sharp)
        "defocus_px": 0.0,
        # lights on mains power (fluorescent tubes, LEDs on cheap drivers) flicker at twice
        # the mains frequency: each row's brightness scaled by 1 + amplitude * sin(2 pi f t)
        # averaged over its exposure, t its exposure's mid-instant (a rolling shutter shows
        # moving bands, a global one a frame-to-frame change); 0: steady light
        "flicker_amplitude": 0.0,
        "flicker_hz": 100.0,
        "read_noise_dn": 1.0,
        "shot_noise_gain_dn": 0.04,
        "vignetting": 0.15,
        "gain": 1.0,
    },
    "binocular": None,  # {"baseline_mm": 62.0, "right_time_offset_s": 0.0}
    "belt": {
        "width_mm": 800.0,
        "loop_mm": 4096.0,
        "texel_mm": 0.5,
        "texture": {"kind": "noise", "feature_mm": 2.0, "contrast": 0.18, "mean": 0.5},
        "tint": [0.55, 0.62, 0.7],
        # Blinn-Phong highlight of a shiny belt (0: matte); the light is the scene's
        # directional light, or a tube light along the travel at world [y_mm, z_mm]
        "specular": 0.0,
        "shininess": 40.0,
        "specular_line_mm": None,
        # a belt that is not flat across (a crowned bed, a belt cupped by wear): its surface
        # stands crown_mm * (1 - (2 y / width)^2) above the plane z = 0 (the edges on it,
        # negative: a trough); flat along the travel; objects rest on it at their centres
        "crown_mm": 0.0,
        "markers": None,  # {"dictionary", "size_mm", "spacing_mm", "inset_mm"}
        "chessboard": None,  # {"inner_corners", "square_mm", "position_mm", "yaw_deg"}
        "speed": {"profile": "constant", "speed_mm_s": 600.0},
    },
    "surroundings": {"mean": 0.22, "contrast": 0.05, "tint": [0.8, 0.8, 0.8]},
    "lighting": {"direction": [0.35, -0.25, 1.0], "ambient": 0.45, "diffuse": 0.55},
    "objects": [],
    "recorder": {
        "nominal_fps": None,  # default: camera fps
        "drop_probability": 0.0,
        "max_burst": 1,
        "rewrite_timestamps": False,
        "codec": "libx264",
        "crf": 14,
        "preset": "fast",
    },
    "truth": {"depth": True, "height": True, "mask": True},
}

OBJECT_DEFAULTS: dict[str, Any] = {
    "kind": "box",
    "size_mm": [100.0, 100.0, 50.0],
    "position_mm": [0.0, 0.0],
    "yaw_deg": 0.0,
    "texture": {"kind": "noise", "feature_mm": 2.5, "contrast": 0.25, "mean": 0.55},
    "tint": [0.85, 0.75, 0.6],
    "specular": 0.0,
    "shininess": 40.0,
    # its own velocity over the belt [along the travel, across], mm/s: a fish sliding as
    # the vessel rolls (0: at rest on the belt, the motion-stereo assumption)
    "slide_mm_s": [0.0, 0.0],
    # a board object: "poses" = "auto" gives one random pose per frame, in front of the camera
    "inner_corners": None,
    "square_mm": None,
    "poses": None,
}

PRESET_NAMES = (
    "lab",
    "lab-sd",
    "lab-grey",
    "lab-grey-sd",
    "mixed-grey",
    "mixed-grey-sd",
    "sea",
    "sea-fisheye",
    "markers",
    "binocular",
    "chessboard-intrinsics",
    "chessboard-intrinsics-fisheye",
    "chessboard-belt",
    "oblique",
    "oblique-sd",
    "oblique-binocular",
    "oblique-binocular-sd",
    "sea-fish-round",
)


def load_scene(preset_or_file: str | Path, overrides: dict[str, Any] | None = None) -> dict:
    """Resolve a scene: defaults <- preset or YAML file <- overrides.

    Args:
        preset_or_file: a built-in preset name (see :data:`PRESET_NAMES`) or a YAML file; a
            file may name a preset to start from with ``base: NAME``.
        overrides: nested dictionary applied last (e.g. ``{"frames": 8}``).

    Returns:
        The fully resolved, validated scene dictionary.
    """
    source = str(preset_or_file)
    spec = _read_spec(preset_or_file)
    scene = _resolve(spec, source)
    if overrides:
        scene = _merge(scene, overrides, where="overrides")
    objects = []
    for i, obj in enumerate(scene["objects"]):
        if not isinstance(obj, dict):
            raise InputError(f"objects[{i}] must be a mapping of object keys", source)
        objects.append(_merge(copy.deepcopy(OBJECT_DEFAULTS), obj, where=source,
                              path=f"objects[{i}].", defaults=OBJECT_DEFAULTS))
    scene["objects"] = objects
    validate_scene(scene, source=source)
    return scene


def _read_spec(preset_or_file: str | Path) -> dict:
    name = str(preset_or_file)
    if name in PRESET_NAMES:
        text = resources.files("motionstereo.synth.presets").joinpath(f"{name}.yaml").read_text()
        source = f"preset {name}"
    else:
        path = Path(preset_or_file)
        if not path.is_file():
            raise InputError(
                f"not a preset ({', '.join(PRESET_NAMES)}) and no such scene file", path
            )
        source = str(path)
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InputError(f"not a UTF-8 text file ({exc})", source) from exc
    try:
        spec = yaml.safe_load(text) or {}
    except (yaml.YAMLError, ValueError, KeyError, RecursionError) as exc:
        # PyYAML raises ValueError or KeyError on a bad tagged scalar such as ``!!int x``
        raise InputError(f"invalid YAML: {exc}", source) from exc
    if not isinstance(spec, dict):
        raise InputError("a scene file must hold a mapping", source)
    return spec


def _resolve(spec: dict, source: str) -> dict:
    spec = dict(spec)
    base = spec.pop("base", None)
    if base is not None:
        if base not in PRESET_NAMES:
            raise InputError(f"base {base!r} is not a preset", source)
        scene = _resolve(_read_spec(base), base)
    else:
        scene = copy.deepcopy(DEFAULTS)
    return _merge(scene, spec, where=source)


#: sub-trees replaced as a whole (their keys depend on a kind or profile they name)
WHOLE = {
    "belt.speed",
    "belt.texture",
    "belt.markers",
    "belt.chessboard",
    "binocular",
    "texture",
    "poses",
}


#: lists whose length may differ from their default's
VARIABLE_LENGTH = {"camera.distortion", "size_mm"}


def _merge(base: dict, update: dict, *, where: str, path: str = "",
           defaults: dict | None = None) -> dict:
    """``base`` updated by ``update``; each value must be of the kind of its key's default
    in ``defaults`` (:data:`DEFAULTS` unless given)."""
    defaults = DEFAULTS if defaults is None else defaults
    out = copy.deepcopy(base)
    for key, value in update.items():
        full = f"{path}{key}"
        if key not in out:
            raise InputError(f"unknown scene key {full!r}", where)
        default = defaults.get(key)
        _check_like_default(default, value, full, where)
        if isinstance(out[key], dict) and isinstance(value, dict) and full not in WHOLE:
            out[key] = _merge(out[key], value, where=where, path=f"{full}.",
                              defaults=default if isinstance(default, dict) else {})
        else:
            out[key] = copy.deepcopy(value)
    return out


#: what a list-valued key may hold (a file gives lists; code may pass tuples and arrays)
_SEQUENCE = (list, tuple, np.ndarray)


def _is_int(value: Any) -> bool:
    """An int (Python or NumPy), not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    """A finite int or float (not a bool, nor an int beyond the float range)."""
    if not (_is_int(value) or isinstance(value, (float, np.floating))):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _check_like_default(default: Any, value: Any, full: str, where: str) -> None:
    """A key whose default is set takes a value of the default's kind: a finite number, a
    flag, a text, a mapping, or a list (of finite numbers, as long as the default, when the
    default is one)."""
    if default is None:
        return
    name = full.split("]", 1)[-1].lstrip(".")  # objects[3].size_mm -> size_mm
    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true or false"
    elif isinstance(default, int):
        ok, kind = _is_number(value) and _is_int(value), "an integer"
    elif isinstance(default, float):
        ok, kind = _is_number(value), "a finite number"
    elif isinstance(default, str):
        ok, kind = isinstance(value, str), "a text"
    elif isinstance(default, dict):
        ok, kind = isinstance(value, dict), "a mapping"
    elif default and all(_is_number(v) for v in default):
        ok = (isinstance(value, _SEQUENCE) and all(_is_number(v) for v in value)
              and (name in VARIABLE_LENGTH or len(value) == len(default)))
        kind = ("a list of finite numbers" if name in VARIABLE_LENGTH
                else f"a list of {len(default)} finite numbers")
    else:
        ok, kind = isinstance(value, _SEQUENCE), "a list"
    if not ok:
        raise InputError(f"scene key {full!r} must be {kind}, got {value!r}", where)


def validate_scene(scene: dict, *, source: str = "scene") -> None:
    """Check ranges and types; raise :class:`InputError` naming the bad key.

    Args:
        scene: a resolved scene.
        source: the file or preset it came from, named in the error.
    """

    def _check(ok: bool, message: str) -> None:
        if not ok:
            raise InputError(message, source)

    cam = scene["camera"]
    _check(int(scene["frames"]) >= 1, "frames must be >= 1")
    _check(cam["model"] in ("pinhole", "fisheye"), "camera.model must be pinhole or fisheye")
    w, h = cam["image_size"]
    _check(w >= 16 and h >= 16, "camera.image_size too small")
    _check(cam["height_mm"] > 0, "camera.height_mm must be > 0")
    _check(cam["fps"] > 0, "camera.fps must be > 0")
    _check(cam["exposure_s"] >= 0, "camera.exposure_s must be >= 0")
    _check(cam["line_time_s"] >= 0, "camera.line_time_s must be >= 0")
    _check(cam.get("interlace") in (None, "top-first", "bottom-first"),
           "camera.interlace must be null, top-first or bottom-first")
    field_s = 0.5 / cam["fps"] if cam.get("interlace") else 0.0
    _check(
        cam["line_time_s"] * h + cam["exposure_s"] + field_s < 1.0 / cam["fps"] + 1e-9,
        "camera: readout (line_time_s * rows) plus exposure (plus the second field's half "
        "interval when interlaced) must fit in one frame interval",
    )
    _check(int(cam["motion_blur_samples"]) >= 1, "camera.motion_blur_samples must be >= 1")
    _check(int(cam["supersample"]) in (1, 2, 3, 4), "camera.supersample must be 1..4")
    _check(_is_number(cam["defocus_px"]) and 0 <= cam["defocus_px"] <= 20,
           "camera.defocus_px must be a number from 0 to 20 (px)")
    _check(_is_number(cam["flicker_amplitude"]) and 0 <= cam["flicker_amplitude"] < 1,
           "camera.flicker_amplitude must be a number in [0, 1)")
    _check(_is_number(cam["flicker_hz"]) and cam["flicker_hz"] >= 0,
           "camera.flicker_hz must be a number >= 0 (Hz)")
    n = 4 if cam["model"] == "fisheye" else 5
    _check(len(cam["distortion"]) in ((4,) if n == 4 else (4, 5, 8)), "camera.distortion size")
    belt = scene["belt"]
    _check(belt["width_mm"] > 0 and belt["loop_mm"] > 0, "belt.width_mm and loop_mm > 0")
    _check(belt["specular"] >= 0 and belt["shininess"] > 0,
           "belt.specular must be >= 0 and belt.shininess > 0")
    _check(_is_number(belt["crown_mm"]) and abs(belt["crown_mm"]) <= belt["width_mm"] / 8,
           "belt.crown_mm must be a number no larger than width_mm / 8 in size")
    line = belt["specular_line_mm"]
    _check(
        line is None
        or (isinstance(line, _SEQUENCE) and len(line) == 2 and all(_is_number(v) for v in line)
            and line[1] > 0),
        "belt.specular_line_mm must be null or [y_mm, z_mm] with z_mm > 0 (above the belt)",
    )
    speed = belt["speed"]
    _check(
        speed.get("profile") in ("constant", "keyframes", "sine"),
        "belt.speed.profile must be constant, keyframes or sine",
    )
    try:
        BeltProfile(speed)
    except (TypeError, ValueError) as exc:  # InputError included
        message = str(exc).removeprefix("scene: ")
        _check(False, message if message.startswith("belt.speed") else f"belt.speed: {message}")
    pp = cam["principal_point_px"]
    _check(pp is None or (isinstance(pp, _SEQUENCE) and len(pp) == 2
                          and all(_is_number(v) for v in pp)),
           "camera.principal_point_px must be null or [cx, cy]")
    for key in ("binocular", "belt.markers", "belt.chessboard"):
        value = scene["binocular"] if key == "binocular" else belt[key.split(".")[1]]
        _check(value is None or isinstance(value, dict), f"{key} must be null or a mapping")
    rec = scene["recorder"]
    _check(0 <= rec["drop_probability"] < 1, "recorder.drop_probability must be in [0, 1)")
    fps = rec["nominal_fps"]
    _check(fps is None or (_is_number(fps) and fps > 0),
           "recorder.nominal_fps must be null or > 0")
    for i, obj in enumerate(scene["objects"]):
        _check(
            obj["kind"] in ("pyramid", "box", "cylinder", "fish", "round-fish", "board"),
            f"objects[{i}].kind unknown: {obj['kind']!r}",
        )
        if obj["kind"] == "board":
            corners = obj["inner_corners"]
            _check(corners is not None, f"objects[{i}]: board needs inner_corners")
            _check(isinstance(corners, _SEQUENCE) and len(corners) == 2
                   and all(_is_int(v) and v >= 2 for v in corners),
                   f"objects[{i}].inner_corners must be [columns, rows], each >= 2")
            _check(obj["square_mm"] is not None, f"objects[{i}]: board needs square_mm")
            _check(_is_number(obj["square_mm"]) and obj["square_mm"] > 0,
                   f"objects[{i}].square_mm must be > 0")


class BeltProfile:
    """Belt travel ``s(t)`` in mm from a speed profile, integrated exactly.

    Profiles: ``constant`` (``speed_mm_s``), ``keyframes`` (``keyframes: [[t_s, v_mm_s],
    ...]``, speed linear between them, held after the last), ``sine`` (``mean_mm_s``,
    ``amplitude_mm_s``, ``period_s``).
    """

    def __init__(self, speed: dict) -> None:
        self.spec = dict(speed)
        needs = {
            "constant": ("speed_mm_s",),
            "keyframes": ("keyframes",),
            "sine": ("mean_mm_s", "amplitude_mm_s", "period_s"),
        }
        profile = speed.get("profile")
        if profile not in needs:
            raise InputError(f"belt.speed.profile must be one of {sorted(needs)}", "scene")
        missing = [k for k in needs[profile] if k not in speed]
        if missing:
            raise InputError(f"belt.speed ({profile}) needs {', '.join(missing)}", "scene")
        if profile == "constant":
            self._knots = np.array([[0.0, float(speed["speed_mm_s"])]])
        elif profile == "keyframes":
            knots = np.asarray(speed["keyframes"], dtype=np.float64)
            if knots.ndim != 2 or knots.shape[1] != 2 or np.any(np.diff(knots[:, 0]) <= 0):
                raise InputError("belt.speed.keyframes must be [[t_s, v], ...] with rising t")
            self._knots = knots
        else:
            self._knots = None
            self._mean = float(speed["mean_mm_s"])
            self._amp = float(speed["amplitude_mm_s"])
            self._period = float(speed["period_s"])
        if self._knots is not None:
            t, v = self._knots[:, 0], self._knots[:, 1]
            self._cum = np.concatenate([[0.0], np.cumsum(np.diff(t) * (v[1:] + v[:-1]) / 2)])

    def speed_mm_s(self, t_s: np.ndarray | float) -> np.ndarray:
        """Belt speed at times ``t_s``."""
        t = np.asarray(t_s, dtype=np.float64)
        if self._knots is None:
            return self._mean + self._amp * np.sin(2 * np.pi * t / self._period)
        return np.interp(t, self._knots[:, 0], self._knots[:, 1])

    def travel_mm(self, t_s: np.ndarray | float) -> np.ndarray:
        """Belt travel since ``t = 0`` (mm) at times ``t_s`` (exact for the profile)."""
        t = np.asarray(t_s, dtype=np.float64)
        if self._knots is None:
            w = 2 * np.pi / self._period
            return self._mean * t + self._amp * (1 - np.cos(w * t)) / w
        tk, vk = self._knots[:, 0], self._knots[:, 1]
        t_rel = t - tk[0]
        idx = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 1)
        dt = t - tk[idx]
        v0 = vk[idx]
        nxt = np.minimum(idx + 1, len(tk) - 1)
        slope = np.where(nxt > idx, (vk[nxt] - v0) / np.maximum(tk[nxt] - tk[idx], 1e-300), 0.0)
        base = self._cum[idx]
        before = t < tk[0]
        return np.where(before, vk[0] * t_rel, base + v0 * dt + 0.5 * slope * dt * dt)
