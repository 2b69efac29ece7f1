"""The products of small runs against stored digests (issue 14: a redesign changes no result).

Four small runs over rendered clips, made by the current code and compared with
``tests/data/digests/products.json``:

* ``lab``: 3 pairs of the SD lab rig (textured belt, threshold segmenter, 2 workers: the
  read-ahead keypoint thread), then the object models (``tracks.csv``, no views);
* ``sea``: the plain white belt at 640x360 (travel measured on the fish, rolling shutter,
  dropped frames, rewritten timestamps, belt contact), one worker;
* ``binocular``: 3 pairs of the rendered rig, with a time offset so the belt speed is
  measured on the left clip;
* ``belt-motion``: the ``belt-motion`` command on the lab clip with the truth masks, and on
  the sea clip with the line-time estimate (``motion.csv``, ``motion.png``, what it prints).

Every file a run writes is digested (SHA-256), except what changes between two identical
runs, found by running twice: wall-clock times (``timings_s``, ``match_s`` and the
``pairs.csv`` column ``match_s``, ``timings`` of the models), the clip's modification time
(``clip_mtime_ns``), the models' hash of the run's files (``run`` in
``models/manifest.json``: it hashes the timings too), and the folders the runs were made in
(their prefix is replaced by ``<base>`` in every JSON, CSV and printed string, so the paths
still count). The rendered
inputs are digested too, so a mismatch says whether the renderer or the pipeline changed.

A PNG is digested by what it holds, not by its bytes: its decoded pixels (shape, dtype,
values) and its text chunks (the products' encodings), so a change of zlib level or PNG
filter (``--png-compression``) changes no digest while any changed pixel does. For the same
reason the pairs' records (``pairs/<pair>.json``) are digested without their files' sizes
and CRC-32s (which are of those bytes; the list of files stays).

Byte identity holds only on the same CPU and libraries (numba's JIT vectorises for the host
CPU, with ``fastmath``; OpenCV dispatches SIMD at run time; parallel reductions split by
thread count). So the file stores the environment key (:func:`environment_key`) with the
digests, and quantised summaries of every array and CSV (:func:`summarise`):

* same environment: the digests must be equal (the **exact** comparison);
* another environment: the summaries are compared within :data:`TOLERANCE` (the **summary**
  comparison); the test prints which one ran and why.

When a change of results is intended, regenerate the file (and say why in the commit)::

    PYTHONPATH=src python tests/pipeline/test_product_digests.py --write

``--check`` runs the comparison outside pytest and prints every difference.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import io
import json
import platform
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

DIGESTS = Path(__file__).resolve().parents[1] / "data" / "digests" / "products.json"
#: JSON keys whose values are wall-clock times or file times (left out wherever they are)
VOLATILE_KEYS = frozenset({"timings_s", "match_s", "clip_mtime_ns", "timings"})
#: top-level keys of particular JSON files that are volatile: the models' manifest names the
#: run by a hash of its summary and pairs.csv, timings included
VOLATILE_FILE_KEYS = {"models/manifest.json": frozenset({"run"})}
#: CSV columns that are wall-clock times
VOLATILE_COLUMNS = frozenset({"match_s"})
#: the summary comparison: a number ``a`` matches the stored ``b`` when
#: ``|a - b| <= abs + rel * |b|``; fractions (of pixels, 0..1) within ``fraction``; row
#: counts of ``frames.csv``/``pairs.csv``/``motion.csv`` exactly, of other CSVs within 1
TOLERANCE = {"abs": 2.0, "rel": 0.02, "fraction": 0.02, "rows": 1}
#: CPU flags that change what numba's JIT and OpenCV's dispatch run
_JIT_FLAGS = ("sse4_1", "sse4_2", "avx", "avx2", "fma", "f16c", "bmi2", "avx512f", "avx512dq",
              "avx512bw", "avx512vl", "avx512cd", "avx512_vnni", "avx512_bf16", "amx_tile",
              "neon", "asimd", "sve")


# ---------------------------------------------------------------------------- the runs
def _render(base: Path) -> dict[str, Path]:
    """Render the three small clips into ``base``; returns their folders."""
    from motionstereo.synth import load_scene, render_clip

    sd = {"image_size": [640, 360], "focal_px": [500.0, 500.0],
          "principal_point_px": [320.9, 178.65]}
    clips = {
        "lab": render_clip(load_scene("lab-sd", {"frames": 8}), base / "clip-lab"),
        "sea": render_clip(load_scene("sea", {"frames": 12, "camera": {
            "image_size": [640, 360], "focal_px": [280.0, 280.0],
            "principal_point_px": [323.0, 176.0], "motion_blur_samples": 1}}),
            base / "clip-sea"),
        "binocular": render_clip(load_scene("binocular", {"frames": 4, "camera": sd}),
                                 base / "clip-binocular"),
    }
    return {k: Path(v) for k, v in clips.items()}


def _run_lab(clip: Path, out: Path) -> None:
    from motionstereo.pipeline.monocular import PipelineConfig
    from motionstereo.pipeline.run import make_segmenter_for, run_clip
    from motionstereo.reconstruct.model_files import build_object_models
    from motionstereo.synth.truth import true_belt_geometry

    geometry = true_belt_geometry(clip)
    run_clip(clip / "clip.mp4", geometry, out, config=PipelineConfig(max_pairs=3),
             segmenter=make_segmenter_for("threshold", geometry), workers=2)
    build_object_models(out, min_views=2, render=False)


def _run_sea(clip: Path, out: Path) -> None:
    from motionstereo.pipeline.monocular import PipelineConfig
    from motionstereo.pipeline.run import make_segmenter_for, run_clip
    from motionstereo.synth.truth import true_belt_geometry

    geometry = true_belt_geometry(clip)
    rig = json.loads((clip / "truth" / "rig.json").read_text())
    config = PipelineConfig(target_disparity_px=30.0, max_height_mm=120.0,
                            line_time_s=float(rig["line_time_s"]), belt_contact="auto",
                            write_clouds=False)
    run_clip(clip / "clip.mp4", geometry, out, config=config,
             segmenter=make_segmenter_for("threshold", geometry), workers=1)


def _run_binocular(clip: Path, out: Path) -> None:
    from motionstereo.pipeline.run_binocular import run_binocular
    from motionstereo.synth.truth import true_belt_geometry, true_rig

    run_binocular(clip / "left.mp4", clip / "right.mp4", true_rig(clip),
                  true_belt_geometry(clip), out, max_pairs=3, time_offset_s=0.002,
                  clouds="objects")


def _run_belt_motion(clips: dict[str, Path], out: Path) -> None:
    from motionstereo.belt.geometry import save_belt
    from motionstereo.cli import main
    from motionstereo.synth.truth import true_belt_geometry

    out.mkdir(parents=True, exist_ok=True)
    printed = io.StringIO()
    for name, extra in (("lab", ["--masks", str(clips["lab"] / "truth" / "mask")]),
                        ("sea", ["--estimate-line-time"])):
        clip = clips[name]
        belt = save_belt(true_belt_geometry(clip), out / f"{name}-belt.yaml")
        with contextlib.redirect_stdout(printed):
            rc = main(["-q", "belt-motion", str(clip / "clip.mp4"), "--camera",
                       str(clip / "camera.yaml"), "--belt", str(belt),
                       "--out", str(out / f"{name}-motion.csv"), *extra])
        assert rc == 0, f"belt-motion on {name} failed"
    (out / "printed.txt").write_text(printed.getvalue())


def make_runs(base: Path) -> tuple[dict[str, Path], dict[str, Path]]:
    """Render the clips and make the four runs under ``base``.

    Returns:
        ``(clips, runs)``: the rendered clip folders and the run folders, by name.
    """
    clips = _render(base)
    runs = {name: base / f"run-{name}" for name in ("lab", "sea", "binocular", "belt-motion")}
    _run_lab(clips["lab"], runs["lab"])
    _run_sea(clips["sea"], runs["sea"])
    _run_binocular(clips["binocular"], runs["binocular"])
    _run_belt_motion(clips, runs["belt-motion"])
    return clips, runs


# ---------------------------------------------------------------------------- digests
def environment_key() -> dict[str, Any]:
    """What byte identity depends on: library versions, the CPU and its JIT-relevant flags,
    the thread counts (numba's parallel reductions split the work by thread)."""
    import av
    import llvmlite
    import llvmlite.binding as llvm
    import numba
    import scipy

    flags: set[str] = set()
    model = platform.processor() or ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() in ("flags", "Features"):
                flags |= set(value.split())
    return {
        "python": platform.python_version(), "machine": platform.machine(),
        "numpy": np.__version__, "opencv": cv2.__version__, "numba": numba.__version__,
        "llvmlite": llvmlite.__version__, "scipy": scipy.__version__, "av": av.__version__,
        "cpu_model": model, "llvm_host_cpu": llvm.get_host_cpu_name(),
        "cpu_flags": sorted(f for f in _JIT_FLAGS if f in flags),
        "numba_threads": int(numba.config.NUMBA_NUM_THREADS),
        "opencv_threads": int(cv2.getNumThreads()),
    }


def _clean_json(value: Any, base: str) -> Any:
    if isinstance(value, dict):
        return {k: _clean_json(v, base) for k, v in value.items() if k not in VOLATILE_KEYS}
    if isinstance(value, list):
        return [_clean_json(v, base) for v in value]
    if isinstance(value, str):
        return value.replace(base, "<base>")
    return value


def _png_content(path: Path) -> bytes:
    """What a PNG holds, as bytes: its decoded pixels (shape, dtype, values) and text chunks
    (not the compressed bytes, which depend on the zlib level and filter)."""
    from motionstereo.io.png import read_text_chunks

    data = path.read_bytes()
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image is not None, f"{path}: not a readable PNG"
    head = json.dumps({"shape": list(image.shape), "dtype": str(image.dtype),
                       "text": read_text_chunks(data)}, sort_keys=True).encode()
    return head + b"\n" + np.ascontiguousarray(image).tobytes()


def _canonical(path: Path, rel: str, base: str) -> bytes:
    """The bytes of ``path`` (``rel`` in its run) that are digested (volatile parts left
    out, PNGs by their content; see the module)."""
    if path.suffix == ".json":
        data = _clean_json(json.loads(path.read_text()), base)
        for key in VOLATILE_FILE_KEYS.get(rel, ()):
            data.pop(key, None)
        if rel.startswith("pairs/") and isinstance(data.get("files"), dict):
            data["files"] = sorted(data["files"])  # which files, not their bytes' CRC
        return json.dumps(data, sort_keys=True).encode()
    if path.suffix == ".png":
        return _png_content(path)
    if path.suffix in (".csv", ".txt", ".yaml"):
        text = path.read_text().replace(base, "<base>")
        if path.suffix != ".csv":
            return text.encode()
        rows = list(csv.reader(io.StringIO(text)))
        drop = {i for i, c in enumerate(rows[0]) if c in VOLATILE_COLUMNS} if rows else set()
        return "\n".join(",".join(c for i, c in enumerate(r) if i not in drop)
                         for r in rows).encode()
    return path.read_bytes()


def digest_folder(folder: Path, base: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` (relative path -> hex), volatile parts out."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            rel = p.relative_to(folder).as_posix()
            out[rel] = hashlib.sha256(_canonical(p, rel, str(base))).hexdigest()
    return out


def _q(x: float) -> float:
    return float(f"{x:.4g}") if np.isfinite(x) else float("nan")


def _summarise_array(a: np.ndarray) -> dict[str, Any]:
    finite = np.isfinite(a) if a.dtype.kind == "f" else np.ones(a.shape, bool)
    v = a[finite].astype(np.float64)
    out: dict[str, Any] = {"shape": list(a.shape), "dtype": str(a.dtype),
                           "finite_fraction": _q(float(finite.mean()) if a.size else 0.0)}
    if v.size:
        p5, p50, p95 = np.percentile(v, [5, 50, 95])
        out.update(p5=_q(p5), p50=_q(p50), p95=_q(p95), mean=_q(float(v.mean())))
    return out


def _summarise_validity(path: Path) -> dict[str, Any]:
    bits = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).astype(np.int64)
    return {"shape": list(bits.shape),
            **{f"bit{b}_fraction": _q(float(((bits >> b) & 1).mean())) for b in range(16)
               if ((bits >> b) & 1).any()}}


def _summarise_csv(path: Path) -> dict[str, Any]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out: dict[str, Any] = {"rows": len(rows)}
    for col in (rows[0] if rows else {}):
        if col in VOLATILE_COLUMNS:
            continue
        try:
            values = np.array([float(r[col]) for r in rows if r[col] not in ("", "nan")])
        except ValueError:
            continue
        if values.size:
            out[f"{col}.median"] = _q(float(np.median(values)))
    return out


def summarise(folder: Path) -> dict[str, dict[str, Any]]:
    """Quantised summaries (4 significant digits) of a run's arrays, validity maps and CSVs."""
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder).as_posix()
        if p.suffix == ".npy":
            out[rel] = _summarise_array(np.load(p))
        elif p.suffix == ".png" and p.parent.name == "validity":
            out[rel] = _summarise_validity(p)
        elif p.suffix == ".csv":
            out[rel] = _summarise_csv(p)
    return out


def record(base: Path, clips: dict[str, Path], runs: dict[str, Path]) -> dict[str, Any]:
    """The digests file's content for runs made under ``base``."""
    return {
        "environment": environment_key(),
        "inputs": {name: digest_folder(clip, base) for name, clip in clips.items()},
        "digests": {name: digest_folder(run, base) for name, run in runs.items()},
        "summaries": {name: summarise(run) for name, run in runs.items()},
    }


def _differences(a: dict[str, str], b: dict[str, str], what: str) -> list[str]:
    out = [f"{what}: {k} missing" for k in sorted(set(b) - set(a))]
    out += [f"{what}: {k} not in the stored digests" for k in sorted(set(a) - set(b))]
    out += [f"{what}: {k} differs" for k in sorted(set(a) & set(b)) if a[k] != b[k]]
    return out


def _close(key: str, a: Any, b: Any, rel_path: str) -> bool:
    if isinstance(b, list | str):
        return a == b
    if key == "rows":
        exact = Path(rel_path).name in ("frames.csv", "pairs.csv") or rel_path.endswith(
            "motion.csv")
        return a == b if exact else abs(a - b) <= TOLERANCE["rows"]
    if not (np.isfinite(a) and np.isfinite(b)):
        return bool(np.isnan(a) and np.isnan(b))
    if "fraction" in key:
        return abs(a - b) <= TOLERANCE["fraction"]
    return abs(a - b) <= TOLERANCE["abs"] + TOLERANCE["rel"] * abs(b)


def summary_differences(made: dict[str, Any], stored: dict[str, Any]) -> list[str]:
    """Where the summaries of ``made`` runs fall outside :data:`TOLERANCE` of ``stored``."""
    out = []
    for name, files in stored.items():
        got = made.get(name, {})
        for rel, s in files.items():
            if rel not in got:
                out.append(f"{name}: {rel} missing")
                continue
            for key, b in s.items():
                a = got[rel].get(key)
                if a is None or not _close(key, a, b, rel):
                    out.append(f"{name}: {rel} {key} = {a}, stored {b}")
        out += [f"{name}: {rel} not in the stored summaries"
                for rel in sorted(set(got) - set(files))]
    return out


def compare(made: dict[str, Any], stored: dict[str, Any]) -> tuple[str, list[str]]:
    """``(comparison, differences)``: ``"exact"`` (digests) on the stored environment,
    ``"summary"`` (quantised summaries within :data:`TOLERANCE`) elsewhere."""
    if made["environment"] == stored["environment"]:
        diffs = []
        for name in stored["digests"]:
            diffs += _differences(made["inputs"].get(name, {}), stored["inputs"].get(name, {}),
                                  f"input {name}")
            diffs += _differences(made["digests"].get(name, {}), stored["digests"][name],
                                  f"run {name}")
        return "exact", diffs
    return "summary", summary_differences(made["summaries"], stored["summaries"])


def _environment_note(made: dict[str, Any], stored: dict[str, Any]) -> str:
    keys = sorted(k for k in stored if made.get(k) != stored[k])
    return ", ".join(f"{k}: {made.get(k)!r} here, {stored[k]!r} stored" for k in keys)


# ---------------------------------------------------------------------------- the test
@pytest.mark.slow
def test_products_match_the_stored_digests(tmp_path: Path) -> None:
    """The four small runs' products are those stored (exactly, on the stored environment)."""
    assert DIGESTS.is_file(), f"{DIGESTS} missing: run this file with --write"
    stored = json.loads(DIGESTS.read_text())
    clips, runs = make_runs(tmp_path)
    made = record(tmp_path, clips, runs)
    comparison, diffs = compare(made, stored)
    note = _environment_note(made["environment"], stored["environment"])
    print(f"product digests: {comparison} comparison"
          + (f" (another environment: {note})" if note else " (same environment)"))
    assert not diffs, (f"{comparison} comparison: {len(diffs)} difference(s):\n"
                       + "\n".join(diffs[:40]))


def test_the_comparison_catches_a_changed_product() -> None:
    """Both comparisons fail on a changed result (a test that cannot fail is a defect)."""
    stored = json.loads(DIGESTS.read_text())
    made = json.loads(json.dumps(stored))
    assert compare(made, stored) == ("exact", [])
    name = "lab"
    rel = next(k for k in made["digests"][name] if k.startswith("height_mm/"))
    made["digests"][name][rel] = "0" * 64
    comparison, diffs = compare(made, stored)
    assert comparison == "exact" and diffs == [f"run {name}: {rel} differs"]
    other = json.loads(json.dumps(stored))
    other["environment"]["numpy"] = "0.0"
    assert compare(other, stored) == ("summary", [])
    summary = other["summaries"][name][rel]
    summary["p50"] = summary["p50"] + 5.0 + 0.05 * abs(summary["p50"])
    comparison, diffs = compare(other, stored)
    assert comparison == "summary" and len(diffs) == 1 and rel in diffs[0]


def _main(argv: list[str] | None = None) -> int:
    import tempfile

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="store the digests of this code")
    parser.add_argument("--check", action="store_true", help="compare and print differences")
    parser.add_argument("--keep", help="make the runs in this folder (kept) instead of a "
                        "temporary one")
    args = parser.parse_args(argv)
    with contextlib.ExitStack() as stack:
        base = Path(args.keep) if args.keep else Path(
            stack.enter_context(tempfile.TemporaryDirectory()))
        base.mkdir(parents=True, exist_ok=True)
        clips, runs = make_runs(base)
        made = record(base, clips, runs)
    if args.write:
        DIGESTS.parent.mkdir(parents=True, exist_ok=True)
        DIGESTS.write_text(json.dumps(made, indent=1, sort_keys=True) + "\n")
        print(f"wrote {DIGESTS}")
    if args.check or not args.write:
        comparison, diffs = compare(made, json.loads(DIGESTS.read_text()))
        print(f"{comparison} comparison: {len(diffs)} difference(s)")
        print("\n".join(diffs))
        return 1 if diffs else 0
    return 0


if __name__ == "__main__":
    sys.exit(_main())
