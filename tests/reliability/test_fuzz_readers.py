"""Fuzz the file readers: a damaged or random file ends in an InputError that names it.

Issue 15, item 8. The readers: camera files (``load_camera``: OpenCV FileStorage YAML and
XML, ROS ``camera_info`` YAML, JSON), ``load_rig``, ``load_belt`` (camera embedded or named),
``load_scene``, ``read_ply``, ``read_pfm``, and the CSV (and JSON) files read back: an image
folder's timestamps CSV, a rendered clip's ``truth/frames.csv`` and ``rig.json``
(``load_truth``), a run's ``pairs.csv`` and ``summary.json`` (evaluate) and ``frames.csv``
(the models' offset to the truth).

Each reader gets random bytes and mutations of a valid file written by the project's own
writer (bytes flipped, inserted or cut, numbers turned into NaN, inf, negative, huge or text,
lines and so keys deleted or doubled, matrices of the wrong size); the mapping formats also
get parsed valid files with keys deleted and values replaced by random JSON values. The
reader must either return its object or raise :class:`InputError` whose message names the
file; any other exception (ValueError, KeyError, IndexError, cv2.error, UnicodeDecodeError
...) fails.

Hypothesis runs derandomized (the same examples on every run, no example database) and
bounded, so the file takes about 10 s; set ``FUZZ_EXAMPLES`` (default 100 per test) to search
longer. The inputs that broke a reader are kept at the end as plain regression tests, each
commented with the exception it raised before.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motionstereo.belt.geometry import BeltGeometry, geometry_from_plane, load_belt, save_belt
from motionstereo.camera.formats import camera_to_dict, load_camera, save_camera
from motionstereo.camera.model import CameraModel
from motionstereo.camera.rig import StereoRig, load_rig, save_rig
from motionstereo.errors import InputError
from motionstereo.io.pfm import read_pfm, write_pfm
from motionstereo.io.ply import read_ply, write_ply
from motionstereo.synth.scene import load_scene
from motionstereo.video.source import ImageFolderSource

#: examples per fuzz test
EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "100"))

FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


# ------------------------------------------------------------------------------ mutations
_NUMBER = re.compile(rb"(?<![\w.])-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")
_BAD_NUMBERS = [
    b".nan", b"nan", b"NaN", b".inf", b"-.inf", b"inf", b"-inf", b"Infinity", b"-1", b"0",
    b"-0.0", b"1e308", b"1e999", b"-1e999", b"123456789012345678901234567890", b"2.5",
    b"abc", b'"x"', b"[]", b"{}", b"[1, 2]", b"[[1], [2, 3]]", b"null", b"", b"true",
    b"-123456789012", b"\xff\xfe", b"1e-320",
]


@st.composite
def mutated(draw: st.DrawFn, valid: bytes) -> bytes:
    """``valid`` after one to four random edits."""
    data = bytearray(valid)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(
            ["number", "number", "number", "drop_number", "flip", "truncate", "insert",
             "delete_line", "delete_line", "duplicate_line", "delete_span"]))
        if not data:
            break
        if op in ("number", "drop_number"):
            spans = [m.span() for m in _NUMBER.finditer(bytes(data))]
            if not spans:
                continue
            a, b = spans[draw(st.integers(0, len(spans) - 1))]
            if op == "drop_number":
                while b < len(data) and data[b : b + 1] in (b",", b" "):
                    b += 1
                new = b""
            else:
                new = draw(st.one_of(
                    st.sampled_from(_BAD_NUMBERS),
                    st.floats().map(lambda v: repr(v).encode()),
                    st.integers(-(10**12), 10**12).map(lambda v: str(v).encode())))
            data[a:b] = new
        elif op == "flip":
            i = draw(st.integers(0, len(data) - 1))
            data[i] = draw(st.integers(0, 255))
        elif op == "truncate":
            del data[draw(st.integers(0, len(data) - 1)):]
        elif op == "insert":
            i = draw(st.integers(0, len(data)))
            data[i:i] = draw(st.one_of(st.binary(min_size=1, max_size=8),
                                       st.sampled_from(_BAD_NUMBERS + [b"\n", b":", b"- "])))
        elif op in ("delete_line", "duplicate_line"):
            lines = bytes(data).split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            if op == "delete_line":
                del lines[i]
            else:
                lines.insert(i, lines[i])
            data = bytearray(b"\n".join(lines))
        else:
            a = draw(st.integers(0, len(data) - 1))
            del data[a : a + draw(st.integers(1, 32))]
    return bytes(data)


def fuzzed(valid: bytes) -> st.SearchStrategy[bytes]:
    """Random bytes, random text, or (mostly) a mutation of ``valid``."""
    return st.one_of(
        st.binary(max_size=256),
        st.text(max_size=128).map(str.encode),
        mutated(valid),
        mutated(valid),
        mutated(valid),
    )


#: JSON / YAML values to put where a number or matrix belongs
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**20), 10**20) | st.floats()
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=3),
    max_leaves=12,
)


@st.composite
def mapping_mutated(draw: st.DrawFn, valid: dict[str, Any]) -> dict[str, Any]:
    """``valid`` with some keys deleted, some values replaced (recursively) or reshaped."""

    def walk(value: Any, depth: int) -> Any:
        if isinstance(value, dict):
            out = {}
            for key, sub in value.items():
                action = draw(st.sampled_from(["keep", "keep", "keep", "recurse", "delete",
                                               "replace"]))
                if action == "delete":
                    continue
                if action == "replace":
                    out[key] = draw(json_values)
                elif action == "recurse" and depth < 4:
                    out[key] = walk(sub, depth + 1)
                else:
                    out[key] = sub
            if draw(st.integers(0, 9)) == 0:
                out[draw(st.text(max_size=6))] = draw(json_values)
            return out
        if isinstance(value, list):
            action = draw(st.sampled_from(["element", "drop", "extend", "nest", "replace"]))
            if not value or action == "replace":
                return draw(json_values)
            i = draw(st.integers(0, len(value) - 1))
            if action == "element":
                return [*value[:i], walk(value[i], depth + 1), *value[i + 1 :]]
            if action == "drop":
                return value[:i] + value[i + 1 :]
            if action == "extend":
                return [*value, draw(json_values)]
            return [value]
        return draw(json_values)

    return walk(valid, 0)


# -------------------------------------------------------------------------------- checking
def check(read: Callable[[Path], Any], path: Path, data: bytes, *,
          names: Path | None = None) -> Any:
    """Write ``data`` to ``path`` and read it: the object, or None after an InputError that
    names the file (or ``names``). Any other exception propagates and fails the test."""
    path.write_bytes(data)
    try:
        return read(path)
    except InputError as exc:
        named = path if names is None else names
        assert str(named) in str(exc), f"the error does not name {named}: {exc}"
        return None


# --------------------------------------------------------------------------------- objects
def make_camera(model: str = "pinhole") -> CameraModel:
    K = np.array([[800.0, 0.0, 319.5], [0.0, 810.0, 239.5], [0.0, 0.0, 1.0]])
    d = np.zeros(4) if model == "fisheye" else np.array([-0.1, 0.02, 0.001, -0.001, 0.0])
    return CameraModel(K, d, (640, 480), model, 0.21)  # type: ignore[arg-type]


def make_rig() -> StereoRig:
    cam = make_camera()
    R, T = np.eye(3), np.array([[-60.0], [0.0], [0.0]])
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(cam.camera_matrix, cam.dist_coeffs,
                                                cam.camera_matrix, cam.dist_coeffs,
                                                cam.image_size, R, T, alpha=0)
    return StereoRig(left=cam, right=cam, R=R, T=T.ravel(), R1=R1, R2=R2, P1=P1, P2=P2, Q=Q,
                     rectified_size=cam.image_size, rms_px=0.3)


def make_belt(camera_path: Path | None = None) -> BeltGeometry:
    geo = geometry_from_plane(make_camera(), [0.0, 0.1, 1.0], 600.0, [1.0, 0.0, 0.0])
    return geo if camera_path is None else geo.with_camera_path(camera_path)


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _valid(work: Path, name: str, write: Callable[[Path], Any]) -> bytes:
    path = work / "valid" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    write(path)
    return path.read_bytes()


# ----------------------------------------------------------------------------- camera files
CAMERA_FILES = {
    "camera.yaml": lambda p: save_camera(make_camera(), p),
    "camera.xml": lambda p: save_camera(make_camera("fisheye"), p),
    "ros.yaml": lambda p: save_camera(make_camera(), p, fmt="ros"),
    "camera.json": lambda p: save_camera(make_camera(), p),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CAMERA_FILES))
def test_fuzz_camera_file(work: Path, name: str) -> None:
    valid = _valid(work, name, CAMERA_FILES[name])
    path = work / f"fuzz_{name}"
    assert isinstance(check(load_camera, path, valid), CameraModel)

    @FUZZ
    @given(fuzzed(valid))
    def run(data: bytes) -> None:
        cam = check(load_camera, path, data)
        assert cam is None or isinstance(cam, CameraModel)

    run()


@pytest.mark.parametrize("fmt", ["json", "yaml"])
def test_fuzz_camera_mapping(work: Path, fmt: str) -> None:
    valid = camera_to_dict(make_camera())
    path = work / f"mapping.{fmt}"

    @FUZZ
    @given(mapping_mutated(valid))
    def run(data: dict) -> None:
        text = json.dumps(data) if fmt == "json" else yaml.safe_dump(data)
        cam = check(load_camera, path, text.encode())
        assert cam is None or isinstance(cam, CameraModel)

    run()


# -------------------------------------------------------------------------------- rig files
def test_fuzz_rig_file(work: Path) -> None:
    valid = _valid(work, "rig.yaml", lambda p: save_rig(make_rig(), p))
    path = work / "fuzz_rig.yaml"
    assert isinstance(check(load_rig, path, valid), StereoRig)

    @FUZZ
    @given(fuzzed(valid))
    def run(data: bytes) -> None:
        rig = check(load_rig, path, data)
        assert rig is None or isinstance(rig, StereoRig)

    run()


# ------------------------------------------------------------------------------- belt files
@pytest.mark.parametrize("camera", ["embedded", "path"])
def test_fuzz_belt_file(work: Path, camera: str) -> None:
    cam_path = work / "valid" / "belt_camera.yaml"
    save_camera(make_camera(), cam_path)
    geo = make_belt(None if camera == "embedded" else cam_path)
    valid = _valid(work, f"belt_{camera}.yaml", lambda p: save_belt(geo, p))
    path = work / "valid" / f"fuzz_belt_{camera}.yaml"  # beside the camera it names
    assert isinstance(check(load_belt, path, valid), BeltGeometry)

    @FUZZ
    @given(fuzzed(valid))
    def run(data: bytes) -> None:
        belt = check(load_belt, path, data)
        assert belt is None or isinstance(belt, BeltGeometry)

    run()


# ------------------------------------------------------------------------------ scene files
def test_fuzz_scene_file(work: Path) -> None:
    spec = {"base": "lab-sd", "frames": 4, "seed": 3,
            "camera": {"image_size": [320, 180], "focal_px": [250.0, 250.0], "fps": 30.0,
                       "distortion": [0.0, 0.0, 0.0, 0.0, 0.0], "tilt_deg": [2.0, 0.0]},
            "belt": {"width_mm": 600.0, "specular_line_mm": [0.0, 900.0],
                     "speed": {"profile": "constant", "speed_mm_s": 400.0}},
            "recorder": {"drop_probability": 0.1},
            "objects": [{"kind": "box", "size_mm": [80.0, 60.0, 40.0],
                         "position_mm": [10.0, 0.0]}]}
    valid = yaml.safe_dump(spec).encode()
    path = work / "scene.yaml"
    assert isinstance(check(load_scene, path, valid), dict)

    @FUZZ
    @given(st.one_of(fuzzed(valid), mapping_mutated(spec).map(
        lambda d: yaml.safe_dump(d).encode())))
    def run(data: bytes) -> None:
        scene = check(load_scene, path, data)
        assert scene is None or isinstance(scene, dict)

    run()


# ------------------------------------------------------------------------------- PLY and PFM
def test_fuzz_ply(work: Path) -> None:
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(6, 3)) * 100
    valid = _valid(work, "cloud.ply", lambda p: write_ply(
        p, xyz, rng.integers(0, 256, (6, 3)).astype(np.uint8), rng.random(6)))
    path = work / "fuzz.ply"
    assert check(read_ply, path, valid)["xyz_mm"].shape == (6, 3)

    @FUZZ
    @given(fuzzed(valid))
    def run(data: bytes) -> None:
        cloud = check(read_ply, path, data)
        if cloud is not None:
            n = len(cloud["xyz_mm"])
            assert cloud["xyz_mm"].shape == (n, 3) and cloud["colour_rgb"].shape == (n, 3)
            assert cloud["confidence"].shape == (n,)

    run()


@pytest.mark.parametrize("channels", [1, 3])
def test_fuzz_pfm(work: Path, channels: int) -> None:
    shape = (3, 4) if channels == 1 else (3, 4, 3)
    image = np.arange(np.prod(shape), dtype=np.float32).reshape(shape)
    valid = _valid(work, f"image{channels}.pfm", lambda p: write_pfm(p, image))
    path = work / f"fuzz{channels}.pfm"
    np.testing.assert_array_equal(check(read_pfm, path, valid), image)

    @FUZZ
    @given(fuzzed(valid))
    def run(data: bytes) -> None:
        arr = check(read_pfm, path, data)
        if arr is not None:
            assert arr.dtype == np.float32 and arr.ndim in (2, 3) and arr.size > 0

    run()


# ------------------------------------------------------------------------------------- CSVs
@pytest.fixture(scope="module")
def image_folder(work: Path) -> Path:
    folder = work / "images"
    folder.mkdir()
    for name in ("a.png", "b.png", "c.png"):
        cv2.imwrite(str(folder / name), np.zeros((4, 4), np.uint8))
    return folder


csv_cells = st.one_of(
    st.sampled_from(["a.png", "b.png", "c.png", "d.png", "0", "1", "2", "-1", "3", "0.033",
                     "nan", "inf", "-inf", "1e999", "", "x", " 1", "0x1", "1_0"]),
    st.floats().map(repr), st.text(max_size=6))


@st.composite
def csv_tables(draw: st.DrawFn, columns: list[str]) -> bytes:
    """A CSV of some of ``columns`` (and strays), rows of plausible and bad cells."""
    header = draw(st.lists(st.sampled_from([*columns, "x", ""]), min_size=1, max_size=5))
    rows = draw(st.lists(st.lists(csv_cells, max_size=len(header) + 1), max_size=5))
    text = "\n".join(",".join(r) for r in [header, *rows]) + "\n"
    return text.encode()


def test_fuzz_timestamps_csv(work: Path, image_folder: Path) -> None:
    valid = b"file,t_s\na.png,0.0\nb.png,0.033333\nc.png,0.066667\n"
    path = work / "timestamps.csv"

    def read(p: Path) -> ImageFolderSource:
        return ImageFolderSource(image_folder, timestamps_csv=p)

    assert len(check(read, path, valid).times_s) == 3

    @FUZZ
    @given(st.one_of(fuzzed(valid), fuzzed(b"frame,t_s\n0,0.0\n1,0.5\n2,1.0\n"),
                     csv_tables(["file", "frame", "t_s"])))
    def run(data: bytes) -> None:
        src = check(read, path, data)
        if src is not None:
            assert len(src.times_s) == len(src.files) == 3
            assert np.all(np.isfinite(src.times_s)) and np.all(np.diff(src.times_s) > 0)

    run()


#: a rendered clip's ``truth/frames.csv`` (as :func:`~motionstereo.synth.clip.render_clip`
#: writes it) and ``rig.json`` (the keys the readers use)
TRUTH_FRAMES = (b"frame,capture_index,t_true_s,t_recorded_s,dropped_before,belt_mm,belt_mid_mm,"
                b"speed_mm_s,line_time_s,exposure_s\n"
                b"0,0,0.000000000,0.000000000,0,0.000000,0.200000,400.000000,0.0e+00,1.0e-03\n"
                b"1,1,0.033333333,0.033333333,0,13.333333,13.533333,400.000000,0.0e+00,1.0e-03\n"
                b"2,3,0.100000000,0.100000000,1,40.000000,40.200000,400.000000,0.0e+00,1.0e-03\n")
TRUTH_RIG = {"exposure_s": 0.001, "belt_speed": {"profile": "constant", "speed_mm_s": 400.0},
             "cameras": {"left": {"centre_world_mm": [0.0, 10.0, 750.0]}}}


def make_truth_folder(folder: Path) -> Path:
    """A clip folder holding only the truth files the readers read."""
    (folder / "truth" / "objects").mkdir(parents=True)
    (folder / "truth" / "frames.csv").write_bytes(TRUTH_FRAMES)
    (folder / "truth" / "rig.json").write_text(json.dumps(TRUTH_RIG))
    (folder / "truth" / "objects" / "objects.json").write_text('{"objects": []}')
    return folder


@pytest.fixture(scope="module")
def truth_folder(work: Path) -> Path:
    return make_truth_folder(work / "clip")


def test_fuzz_truth_files(truth_folder: Path) -> None:
    from motionstereo.synth.truth import ClipTruth, load_truth

    truth = truth_folder / "truth"
    files = {"frames.csv": TRUTH_FRAMES, "rig.json": json.dumps(TRUTH_RIG).encode()}
    assert isinstance(load_truth(truth_folder), ClipTruth)

    @FUZZ
    @given(st.sampled_from(sorted(files)).flatmap(
        lambda name: st.tuples(st.just(name), fuzzed(files[name]))))
    def run(case: tuple[str, bytes]) -> None:
        name, data = case
        try:
            got = check(lambda _: load_truth(truth_folder), truth / name, data)
            assert got is None or isinstance(got, ClipTruth)
        finally:
            (truth / name).write_bytes(files[name])

    run()


PAIRS_CSV = (b"pair,left_frame,right_frame,baseline_mm,status,travel_px,travel_sigma_px,"
             b"belt_contact_mm,valid_fraction,objects,match_s,foreground,segmentation_check\n"
             b"0,0,1,13.3,ok,17.9,0.02,,0.93,1,0.41,motion,\n"
             b"1,1,2,26.7,ok,35.8,0.03,0.4,0.91,0,0.40,motion,ok\n")
RUN_FRAMES = (b"frame,t_recorded_s,t_s,travel_px,travel_mm,sigma_px,source,dropped,position_mm,"
              b"speed_mm_s,note\n"
              b"0,0.000000,0.000000,0.00000,0.00000,0.00000,start,0,0.0000,400.000,\n"
              b"1,0.033333,0.033333,17.90000,13.33333,0.02000,flow,0,13.3333,400.000,\n")


RUN_FILES = {"pairs.csv": PAIRS_CSV, "frames.csv": RUN_FRAMES,
             "summary.json": b'{"complete": true, "pairs": 2}'}


def make_run_folder(out: Path) -> Path:
    """A run's output folder holding only the files the readers read."""
    out.mkdir()
    for name, data in RUN_FILES.items():
        (out / name).write_bytes(data)
    return out


def test_fuzz_run_files(work: Path, truth_folder: Path) -> None:
    """A run's files read back: ``pairs.csv`` (evaluate), ``frames.csv`` (the models'
    offset to the truth), ``summary.json``."""
    from motionstereo.evaluate.reconstruction import _read_pairs, model_offset_to_belt0_mm

    out = make_run_folder(work / "run")
    files = RUN_FILES
    assert len(_read_pairs(out)) == 2
    assert model_offset_to_belt0_mm(out, truth_folder).shape == (3,)

    def read(name: str) -> Any:
        if name == "frames.csv":
            return model_offset_to_belt0_mm(out, truth_folder)
        return _read_pairs(out)

    @FUZZ
    @given(st.sampled_from(sorted(files)).flatmap(
        lambda name: st.tuples(st.just(name), st.one_of(
            fuzzed(files[name]), csv_tables(files[name].split(b"\n")[0].decode().split(","))))))
    def run(case: tuple[str, bytes]) -> None:
        name, data = case
        try:  # an incomplete run is named by its folder
            check(lambda _: read(name), out / name, data,
                  names=out if name == "summary.json" else None)
        finally:
            (out / name).write_bytes(files[name])

    run()


# ------------------------------------------------------------- regressions the fuzzer found
def _raises_naming(read: Callable[[Path], Any], path: Path, match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        read(path)
    assert str(path) in str(info.value)


def _edited(tmp_path: Path, name: str, write: Callable[[Path], Any], old: str, new: str,
            *, regex: bool = False) -> Path:
    """A valid file written by ``write``, its first ``old`` (a pattern when ``regex``)
    replaced by ``new`` (lone surrogates stand for bytes that are not UTF-8)."""
    write(tmp_path / f"valid_{name}")
    text = (tmp_path / f"valid_{name}").read_text()
    edited = re.sub(old, new, text, count=1, flags=re.S) if regex else text.replace(old, new, 1)
    assert edited != text
    path = tmp_path / name
    path.write_bytes(edited.encode("utf-8", "surrogateescape"))
    return path


@pytest.mark.parametrize(("old", "new", "match"), [
    # OpenCV allocated what the damaged count said (51 GB): cv2.error
    ("rows: 3", "rows: .nan", "'camera_matrix' is not a matrix"),
    ("rows: 3", "rows: 99999", "'camera_matrix': a 99999x3 matrix is out of range"),
    # a map that is no matrix, or a bad dt: cv2.error
    ("dt: d", "dt: x", "'camera_matrix' is not a readable matrix"),
    ("   rows: 3\n   cols: 3\n   dt: d\n", "   rows: 3\n   cols: 3\n", "readable matrix"),
    # non-UTF-8 text in a FileStorage string: UnicodeDecodeError
    ("pinhole", "\udc80pinhole", "'distortion_model' is not UTF-8"),
])
def test_damaged_opencv_camera_file(tmp_path: Path, old: str, new: str, match: str) -> None:
    path = _edited(tmp_path, "camera.yaml", lambda p: save_camera(make_camera(), p), old, new)
    _raises_naming(load_camera, path, match)


@pytest.mark.parametrize(("data", "match"), [
    (b"\x80", "not valid YAML"),  # UnicodeDecodeError
    (b"image_width: !!int x\n", "not valid YAML"),  # PyYAML's ValueError
    (b"image_width: !!bool maybe\n", "not valid YAML"),  # PyYAML's KeyError
    (b"%YAML:1.0\n- 1\n- 2\n", "map of keys at the top level"),  # cv2.error
])
def test_unreadable_camera_file(tmp_path: Path, data: bytes, match: str) -> None:
    path = tmp_path / "camera.yaml"
    path.write_bytes(data)
    _raises_naming(load_camera, path, match)


def test_bad_ros_and_json_camera_sizes(tmp_path: Path) -> None:
    path = _edited(tmp_path, "ros.yaml", lambda p: save_camera(make_camera(), p, fmt="ros"),
                   "rows: 3", "rows: .nan")  # ValueError from int(nan)
    _raises_naming(load_camera, path, "'rows' and 'cols' must be integers")
    path = tmp_path / "cam.json"
    path.write_text(json.dumps({**camera_to_dict(make_camera()), "image_width": None,
                                "image_size": [[640], [480, 1]]}))  # ValueError: ragged
    _raises_naming(load_camera, path, r"must hold \[width, height\]")


def test_damaged_rig_file(tmp_path: Path) -> None:
    path = _edited(tmp_path, "rig.yaml", lambda p: save_rig(make_rig(), p),
                   "rectified_width: 640", "rectified_width: .nan")  # ValueError
    _raises_naming(load_rig, path, "'rectified_width' must be a positive integer")
    path = _edited(tmp_path, "rig.yaml", lambda p: save_rig(make_rig(), p),
                   "data: [ -60.", "data: [ .nan")
    _raises_naming(load_rig, path, "'T' has non-finite values")


def test_damaged_belt_file(tmp_path: Path) -> None:
    write = lambda p: save_belt(make_belt(), p)  # noqa: E731
    # BeltGeometry's own errors did not name the file
    path = _edited(tmp_path, "belt.yaml", write, "data: [ 1., 0., 0. ]", "data: [ 0., 0., 0. ]")
    _raises_naming(load_belt, path, "zero-length direction")
    path = _edited(tmp_path, "belt.yaml", write, r"(homography:.*?data: \[).*?\]",
                   r"\1 0., 0., 0., 0., 0., 0., 0., 0., 1. ]", regex=True)
    _raises_naming(load_belt, path, "homography must be a finite, invertible")
    # a referenced camera that cannot be read: the error named only the camera file
    camera = tmp_path / "camera.yaml"
    camera.write_bytes(b"\x80")
    path = tmp_path / "ref.yaml"
    save_belt(make_belt(camera), path)
    _raises_naming(load_belt, path, r"key 'camera': .*camera\.yaml: not valid YAML")


@pytest.mark.parametrize(("old", "new", "match"), [
    ("element vertex 6", "element vertex .nan", "bad vertex count '.nan'"),  # ValueError
    ("element vertex 6", "element vertex", "bad vertex count ''"),  # IndexError
    # another layout was read as write_ply's, silently wrong
    ("property float confidence", "property double confidence", "vertex properties"),
    ("property uchar red\n", "", "vertex properties"),
])
def test_damaged_ply(tmp_path: Path, old: str, new: str, match: str) -> None:
    write_ply(tmp_path / "valid.ply", np.zeros((6, 3)))
    path = tmp_path / "cloud.ply"
    path.write_bytes((tmp_path / "valid.ply").read_bytes().replace(old.encode(), new.encode()))
    _raises_naming(read_ply, path, match)


@pytest.mark.parametrize(("text", "match"), [
    ("\udc80", "not a UTF-8 text file"),  # UnicodeDecodeError
    ("frames: !!int x\n", "invalid YAML"),  # ValueError
    ("frames: null\n", "'frames' must be an integer"),  # TypeError
    ("frames: 1e3\n", "'frames' must be an integer"),  # a YAML 1.1 string: TypeError
    ("camera: {image_size: 5}\n", "'camera.image_size' must be a list of 2"),  # TypeError
    ("camera: {fps: .inf}\n", "'camera.fps' must be a finite number"),  # accepted
    ("belt: {speed: null}\n", "'belt.speed' must be a mapping"),  # AttributeError
    ("belt: {speed: {profile: constant, speed_mm_s: fast}}\n", "belt.speed"),  # accepted
    ("belt: {specular_line_mm: 5}\n", "specular_line_mm"),  # TypeError
    ("belt: {specular_line_mm: [0, '!']}\n", "specular_line_mm"),  # ValueError
    ("objects: [3]\n", r"objects\[0\] must be a mapping"),  # AttributeError
    ("objects: [{colour: red}]\n", r"unknown scene key 'objects\[0\]\.colour'"),  # unnamed
    ("camera: {fps: -1}\n", "camera.fps must be > 0"),  # named 'scene', not the file
])
def test_bad_scene_file(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "scene.yaml"
    path.write_bytes(("base: lab-sd\n" + text).encode("utf-8", "surrogateescape"))
    _raises_naming(load_scene, path, match)


@pytest.mark.parametrize(("text", "match"), [
    (b"file,t_s\n\x80,0\n", "not a readable CSV"),  # UnicodeDecodeError
    (b"file,t_s\n,0.5\n", "line 2: no file name"),  # KeyError 'frame'
    (b"file,t_s\na.png,inf\nb.png,1\nc.png,2\n", "line 2: t_s must be a finite"),  # accepted
    (b"file,t_s\na.png,0\nb.png,0\nc.png,1\n", "same time stamp"),  # named the folder
])
def test_bad_timestamps_csv(tmp_path: Path, text: bytes, match: str) -> None:
    folder = tmp_path / "images"
    folder.mkdir()
    for name in ("a.png", "b.png", "c.png"):
        cv2.imwrite(str(folder / name), np.zeros((4, 4), np.uint8))
    path = tmp_path / "times.csv"
    path.write_bytes(text)
    _raises_naming(lambda p: ImageFolderSource(folder, timestamps_csv=p), path, match)


@pytest.mark.parametrize(("name", "data", "match"), [
    ("frames.csv", b"\x80", "not a readable CSV"),  # UnicodeDecodeError
    ("frames.csv", TRUTH_FRAMES.split(b"\n")[0] + b"\n", "no frames"),  # IndexError
    ("frames.csv", TRUTH_FRAMES.replace(b"13.333333", b"x"), "column 'belt_mm'"),  # ValueError
    ("frames.csv", TRUTH_FRAMES.replace(b"\n2,3,", b"\n2.5,3,"), "frame numbers"),  # cut to 2
    ("frames.csv", TRUTH_FRAMES.replace(b"\n2,3,", b"\n1e300,3,"), "frame numbers"),  # garbage
    ("rig.json", b"{", "not valid JSON"),  # JSONDecodeError
    ("rig.json", b"[]", "expected a JSON object"),  # TypeError later
])
def test_bad_truth_file(tmp_path: Path, name: str, data: bytes, match: str) -> None:
    from motionstereo.synth.truth import load_truth

    folder = make_truth_folder(tmp_path / "clip")
    (folder / "truth" / name).write_bytes(data)
    _raises_naming(lambda _: load_truth(folder), folder / "truth" / name, match)


@pytest.mark.parametrize(("name", "data", "match"), [
    ("summary.json", b"{", "not a run summary"),  # JSONDecodeError
    ("summary.json", b"[]", "not a run summary"),  # AttributeError
    ("pairs.csv", b"\x80", "not a readable CSV"),  # UnicodeDecodeError
    ("pairs.csv", PAIRS_CSV.replace(b"\n1,1,2,", b"\n1,x,2,"), "line 3: bad pair"),  # later
    ("frames.csv", RUN_FRAMES.split(b"\n")[0] + b"\n", "no frames"),  # StopIteration
    ("frames.csv", RUN_FRAMES.replace(b"start,0,0.0000", b"start,0,?"), "position_mm"),
])
def test_bad_run_file(tmp_path: Path, name: str, data: bytes, match: str) -> None:
    from motionstereo.evaluate.reconstruction import _read_pairs, model_offset_to_belt0_mm

    out = make_run_folder(tmp_path / "run")
    truth = make_truth_folder(tmp_path / "clip")
    (out / name).write_bytes(data)
    if name == "frames.csv":
        _raises_naming(lambda _: model_offset_to_belt0_mm(out, truth), out / name, match)
    else:
        _raises_naming(lambda _: _read_pairs(out), out / name, match)
