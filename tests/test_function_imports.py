"""Imports at the module's top (``docs/architecture.md``, invariant 5; issue 14.3).

An import inside a function hides an edge between modules from a reader (``test_layers.py``
reads those too, but nobody else does), so every function-level import under ``src/`` must be
in one of these classes:

1. **a command's path**: in a command module (``cli.py``, ``cli_*.py``, ``__main__.py``), in
   its ``run`` or a function only ``run`` reaches, never one ``add_arguments`` reaches:
   ``motionstereo X --help`` builds the command's parser without loading what it runs.
2. **an optional package**: a package of one of ``pyproject.toml``'s extras (by its import
   name, :data:`motionstereo.errors.OPTIONAL_PACKAGES`, which turns its absence into a clear
   error), or one of :data:`OTHER_OPTIONAL` (a POSIX-only module, pandas' optional engine).
3. **listed** in :data:`KNOWN_FUNCTION_IMPORTS` with a one-line reason (a cycle, a measured
   import time, a library that must not load before its threads are sized), or a file
   another branch owns. The list may only shrink: an entry whose import has moved to the
   top (or is now in class 1 or 2) fails, naming the entry to delete.
"""

from __future__ import annotations

import ast
import functools
import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import motionstereo
from motionstereo.errors import OPTIONAL_PACKAGES

SRC = Path(motionstereo.__file__).parent
ROOT = SRC.parents[1]
#: the extras of pyproject.toml that are not run-time packages of the library
NOT_RUNTIME_EXTRAS = {"test", "all"}

#: modules that may be missing where motionstereo runs, besides the extras' packages
OTHER_OPTIONAL: dict[str, str] = {
    "fcntl": "POSIX only (io.lock falls back to the lock file alone)",
    "resource": "POSIX only (batch.tasks reports no peak RSS without it)",
    "pyarrow": "pandas' optional Parquet engine, not a dependency of motionstereo",
    "motionstereo.synth": "the renderer: needs the synth extra (Open3D) at its top",
}

_NO_NUMBA = "import motionstereo.batch loads no numba: a worker sets NUMBA_NUM_THREADS first"
_WORKER = "batch.tasks imports the standard library only: a worker imports it before sizing threads"
_STEREO_CV2 = ("import motionstereo.stereo loads no OpenCV (its kernels are numba): only colour "
               "input, the NaN-free 3/5 median and the LK refinement use it")
_PRESET_CYCLE = ("cycle: stereo.matcher registers the MC-CNN presets by name and imports this "
                 "module when one is asked for")
_LIGHT = "import motionstereo loads no OpenCV, NumPy or pandas (tests/cli/test_lazy_commands.py)"

#: "path::function: module" -> why it is imported inside the function; may only shrink
KNOWN_FUNCTION_IMPORTS: dict[str, str] = {
    "api.py::PairView._npy: numpy": _LIGHT,
    "api.py::_after_run: motionstereo.reconstruct.model_files": _LIGHT,
    "api.py::_after_run: motionstereo.report": _LIGHT,
    "api.py::_segmenter: motionstereo.pipeline.run": _LIGHT,
    "api.py::PairView._png: cv2": _LIGHT,
    "api.py::PairView.colour_rgb: numpy": _LIGHT,
    "api.py::PairView.confidence: numpy": _LIGHT,
    "api.py::Reconstruction._table: motionstereo.reconstruct.model_files": _LIGHT,
    "api.py::Reconstruction.models: motionstereo.reconstruct.model_files": _LIGHT,
    "api.py::Reconstruction.models: motionstereo.report": _LIGHT,
    "api.py::Reconstruction.models_missing: motionstereo.reconstruct.model_files": _LIGHT,
    "api.py::Reconstruction.tracks: motionstereo.reconstruct.model_files": _LIGHT,
    "api.py::Reconstruction.tracks: pandas": _LIGHT,
    "api.py::_belt_geometry: motionstereo.pipeline.run": _LIGHT,
    "api.py::_folder_timing: motionstereo.video.source": _LIGHT,
    "api.py::_pipeline_config: motionstereo.pipeline.monocular": _LIGHT,
    "api.py::_read_table: pandas": _LIGHT,
    "api.py::reconstruct: motionstereo.pipeline.run": _LIGHT,
    "api.py::reconstruct_binocular: motionstereo.belt.geometry": _LIGHT,
    "api.py::reconstruct_binocular: motionstereo.camera.rig": _LIGHT,
    "api.py::reconstruct_binocular: motionstereo.pipeline.run_binocular": _LIGHT,
    "batch/__init__.py::_fuse_models: motionstereo.reconstruct.model_files": _NO_NUMBA,
    "batch/__init__.py::finished_run: motionstereo.pipeline.monocular": _NO_NUMBA,
    "batch/__init__.py::finished_run: motionstereo.pipeline.run": _NO_NUMBA,
    "batch/manifest.py::_check_settings: motionstereo.pipeline.monocular": _NO_NUMBA,
    "batch/manifest.py::_pooled_names: motionstereo.pipeline.products": _NO_NUMBA,
    "batch/manifest.py::_pooled_names: motionstereo.reconstruct.model_files": _NO_NUMBA,
    "batch/manifest.py::_yaml_clips: yaml":
        "PyYAML (0.13-0.17 s here) only for a YAML clip list: batch --help does without",
    "batch/manifest.py::setting_types: motionstereo.pipeline.monocular": _NO_NUMBA,
    "batch/results.py::write_parquet: pandas":
        "pandas (2.8-3.6 s here, 357 modules) only for Parquet: batch --help does without",
    "batch/results.py::write_pooled: motionstereo.reconstruct.model_files": _NO_NUMBA,
    "batch/segments.py::count_frames: av":
        "PyAV (0.5-0.6 s here) only for a clip that does not declare its frames",
    "batch/segments.py::retrack: motionstereo.reconstruct.measure": _NO_NUMBA,
    "batch/segments.py::retrack: motionstereo.segment.tracking": _NO_NUMBA,
    "batch/segments.py::retrack: motionstereo.stereo.result": _NO_NUMBA,
    "batch/segments.py::track_rows: motionstereo.reconstruct.model_files": _NO_NUMBA,
    "batch/segments.py::track_rows: motionstereo.reconstruct.measure": _NO_NUMBA,
    "batch/tasks.py::limit_threads: cv2": _WORKER,
    "batch/tasks.py::limit_threads: numba": _NO_NUMBA,
    "belt/estimate.py::refine_rigid_travel: scipy.optimize":
        "SciPy's optimizer (240 modules, 0.6 s here) only to refine: synth.truth imports this",
    "camera/media.py::count_video_frames: av":
        "PyAV (0.5-0.6 s here) only to decode: calibrate-camera --help loads this module",
    "camera/media.py::iter_video_gray: av":
        "PyAV (0.5-0.6 s here) only to decode: calibrate-camera --help loads this module",
    "export/__init__.py::_Run.labels: motionstereo.segment.base":
        "segment loads numba and SciPy (447 modules, 4-6 s here): export --help does without",
    "pipeline/_workers.py::_threadsafe_numba: numba": _NO_NUMBA,
    "report/data.py::read_height: motionstereo.pipeline.products":
        "pipeline.products loads numba (489 modules, 3.5-8 s here): report --help does without",
    "segment/base.py::_registry: motionstereo.segment.belt_model":
        "a cycle: each segmenter module imports segment.base",
    "segment/base.py::_registry: motionstereo.segment.external":
        "a cycle: each segmenter module imports segment.base",
    "segment/base.py::_registry: motionstereo.segment.onnx":
        "a cycle: each segmenter module imports segment.base",
    "segment/base.py::_registry: motionstereo.segment.threshold":
        "a cycle: each segmenter module imports segment.base",
    "stereo/_checks.py::to_gray: cv2": _STEREO_CV2,
    "stereo/cost/mccnn.py::preset_accurate: motionstereo.stereo.matcher": _PRESET_CYCLE,
    "stereo/cost/mccnn.py::preset_fast: motionstereo.stereo.matcher": _PRESET_CYCLE,
    "stereo/refine.py::gradient_subpixel: cv2": _STEREO_CV2,
    "stereo/refine.py::median_filter: cv2": _STEREO_CV2,
    "video/source.py::PyAVSource.__init__: av":
        "PyAV (0.5-0.6 s here) only to decode: run --help loads this module",
}


def _is_cli(rel: Path) -> bool:
    return rel.name in ("cli.py", "__main__.py") or rel.name.startswith("cli_")


def _modules(node: ast.Import | ast.ImportFrom) -> list[str]:
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    return [node.module or ""] if node.level == 0 else [f"{'.' * node.level}{node.module or ''}"]


def function_imports(tree: ast.Module) -> list[tuple[str, str, str]]:
    """``(top-level definition, qualified function, module)`` of each import inside a
    function (or method) of ``tree``, in order."""
    found: list[tuple[str, str, str]] = []

    def visit(node: ast.AST, top: str, qual: str, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                visit(child, top or child.name, f"{qual}.{child.name}" if qual else child.name,
                      in_function or not isinstance(child, ast.ClassDef))
            elif isinstance(child, ast.Import | ast.ImportFrom):
                if in_function:
                    found.extend((top, qual, module) for module in _modules(child))
            else:
                visit(child, top, qual, in_function)

    visit(tree, "", "", False)
    return found


def command_path(tree: ast.Module) -> set[str]:
    """The top-level functions of a command module that ``run`` reaches and
    ``add_arguments`` does not (by the module's own names they mention)."""
    functions = {node.name: node for node in tree.body
                 if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)}
    mentions = {name: {n.id for n in ast.walk(node) if isinstance(n, ast.Name)} & set(functions)
                for name, node in functions.items()}

    def reach(start: str) -> set[str]:
        seen, todo = set(), [start] if start in functions else []
        while todo:
            name = todo.pop()
            if name not in seen:
                seen.add(name)
                todo.extend(mentions[name] - seen)
        return seen

    return reach("run") - reach("add_arguments")


@functools.cache
def optional_packages() -> frozenset[str]:
    """Import names of the packages of ``pyproject.toml``'s run-time extras, and
    :data:`OTHER_OPTIONAL`."""
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    names: set[str] = set()
    for extra, requirements in extras.items():
        if extra in NOT_RUNTIME_EXTRAS:
            continue
        for requirement in requirements:
            match = re.match(r"([A-Za-z0-9_.-]+)(\[([^\]]*)\])?", requirement)
            if match.group(1) == "motionstereo":  # an extra of extras
                continue
            names.add(match.group(1).lower().replace("-", "_"))
            names.update(e.strip() for e in (match.group(3) or "").split(",") if e.strip())
    return frozenset(names | set(OPTIONAL_PACKAGES) | {m for m in OTHER_OPTIONAL if "." not in m})


def allowed_class(rel: Path, top: str, module: str, path_of_command: set[str]) -> str | None:
    """Which class of the module docstring allows this import; None when none does."""
    if _is_cli(rel) and top in path_of_command:
        return "command path"
    if module.split(".")[0] in optional_packages() or any(
            module == name or module.startswith(name + ".") for name in OTHER_OPTIONAL):
        return "optional"
    return None


def _key(rel: Path, qual: str, module: str) -> str:
    return f"{rel.as_posix()}::{qual}: {module}"


@functools.cache
def unclassed() -> frozenset[str]:
    """``path::function: module`` of each function-level import under ``src`` in no class."""
    found: set[str] = set()
    for path in sorted(SRC.rglob("*.py")):
        rel, tree = path.relative_to(SRC), ast.parse(path.read_text(), str(path))
        on_path = command_path(tree) if _is_cli(rel) else set()
        found.update(_key(rel, qual, module) for top, qual, module in function_imports(tree)
                     if allowed_class(rel, top, module, on_path) is None)
    return frozenset(found)


def test_every_function_level_import_has_a_reason() -> None:
    new = sorted(unclassed() - set(KNOWN_FUNCTION_IMPORTS))
    assert not new, ("imports inside functions with no reason (move them to the module's top, "
                     "or see tests/test_function_imports.py): " + "; ".join(new))


def test_the_listed_imports_are_still_inside_their_functions() -> None:
    """An import moved to the top (or now allowed by its class) leaves the list."""
    mended = sorted(set(KNOWN_FUNCTION_IMPORTS) - unclassed())
    assert not mended, f"remove from KNOWN_FUNCTION_IMPORTS: {mended}"


def test_each_listed_import_has_a_one_line_reason() -> None:
    bad = [key for key, why in KNOWN_FUNCTION_IMPORTS.items() if not why.strip() or "\n" in why]
    assert not bad, bad


def test_every_extra_package_names_its_extra_when_missing() -> None:
    """Class 2's packages are exactly those whose absence ``missing_extra`` explains (and
    the platform ones): an extra's package added to ``pyproject.toml`` only must be named in
    ``errors.OPTIONAL_PACKAGES`` too."""
    from_pyproject = optional_packages() - set(OTHER_OPTIONAL)
    assert from_pyproject - set(OPTIONAL_PACKAGES) <= {"mccnn"}, (  # imported as mc_cnn
        sorted(from_pyproject - set(OPTIONAL_PACKAGES)))
    assert {"open3d", "torch", "onnxruntime", "matplotlib", "dask", "distributed",
            "dask_jobqueue"} <= from_pyproject


def test_the_classes_tell_a_command_path_from_a_hidden_edge() -> None:
    source = '''
import argparse

def add_arguments(parser):
    from motionstereo.io.product_list import PRODUCTS
    parser.add_argument("--products", type=_parse)

def _parse(text):
    import yaml
    return yaml.safe_load(text)

def run(args):
    from motionstereo.api import reconstruct
    return _report(reconstruct(args.clip))

def _report(rec):
    import numpy as np
    import open3d
    return np.asarray(rec)

class Lazy:
    def method(self):
        from motionstereo.pipeline.run import run_clip
'''
    tree = ast.parse(source)
    found = function_imports(tree)
    assert found == [("add_arguments", "add_arguments", "motionstereo.io.product_list"),
                     ("_parse", "_parse", "yaml"),
                     ("run", "run", "motionstereo.api"),
                     ("_report", "_report", "numpy"), ("_report", "_report", "open3d"),
                     ("Lazy", "Lazy.method", "motionstereo.pipeline.run")]
    on_path = command_path(tree)
    assert on_path == {"run", "_report"}
    classes = {(qual, module): allowed_class(Path("x/cli.py"), top, module, on_path)
               for top, qual, module in found}
    assert classes == {("add_arguments", "motionstereo.io.product_list"): None,
                       ("_parse", "yaml"): None,  # add_arguments reaches it
                       ("run", "motionstereo.api"): "command path",
                       ("_report", "numpy"): "command path",
                       ("_report", "open3d"): "command path",
                       ("Lazy.method", "motionstereo.pipeline.run"): None}
    # the same functions in a library module: only the optional package is allowed
    assert [module for top, _, module in found
            if allowed_class(Path("x/lib.py"), top, module, set())] == ["open3d"]
    assert allowed_class(Path("x/lib.py"), "f", "motionstereo.synth.truth", set()) == "optional"
    assert allowed_class(Path("x/lib.py"), "f", "motionstereo.synthetic", set()) is None


def test_importing_the_batch_package_loads_no_numba() -> None:
    """The reason of the entries marked ``_NO_NUMBA``: a batch worker (spawned, so it imports
    ``motionstereo.batch`` afresh) sets ``NUMBA_NUM_THREADS`` after that import and before
    numba's, which reads it once."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(SRC.parent), *filter(None, [os.environ.get("PYTHONPATH")])])}
    done = subprocess.run(
        [sys.executable, "-c", "import json, sys, motionstereo.batch, motionstereo.batch.cli; "
         "print(json.dumps(sorted(sys.modules)))"],
        capture_output=True, text=True, env=env, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    loaded = set(json.loads(done.stdout))
    assert "motionstereo.batch.pool" in loaded  # what a worker imports to start
    assert not {"numba", "pandas", "av"} & loaded, sorted({"numba", "pandas", "av"} & loaded)
