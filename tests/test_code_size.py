"""Size limits on the code, each with today's offenders as a baseline that may only shrink.

- No function over ``MAX_FUNCTION_LINES`` lines (``end_lineno - lineno + 1`` of its ``def``)
  outside numba kernels (``@njit``/``@jit``, any spelling: their bodies are loops that numba
  compiles as one unit). ``KNOWN_LONG_FUNCTIONS`` lists today's offenders.
- ruff's C901 (complexity) and PLR0913 (parameters, keyword-only ones included) with the
  limits in ``pyproject.toml``; ``KNOWN_RUFF_OFFENDERS`` lists today's offenders, and the
  ``per-file-ignores`` there must be exactly their files (so ``ruff check`` stays clean and a
  listed file cannot gain another offender unnoticed).

A baseline entry that is no longer over its limit, or no longer exists, fails too: mend the
function, delete its entry (the failure names it).
"""

from __future__ import annotations

import ast
import functools
import json
import subprocess
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the folders whose functions the limits apply to
CHECKED = ("src", "benchmarks", "tests")
MAX_FUNCTION_LINES = 100
NUMBA_DECORATORS = {"njit", "jit"}

#: "path::qualified name" of the functions over MAX_FUNCTION_LINES; empty since 2026-12-20
#: (issue 14), and it may only stay so
KNOWN_LONG_FUNCTIONS: set[str] = set()

#: "path::qualified name: rule" of today's C901/PLR0913 offenders (issue 14); may only shrink
KNOWN_RUFF_OFFENDERS: set[str] = {
    "src/motionstereo/api.py::reconstruct: PLR0913",
    "src/motionstereo/batch/__init__.py::run_batch: PLR0913",
    "src/motionstereo/batch/manifest.py::_csv_clips: C901",
    "src/motionstereo/belt/geometry.py::load_belt: C901",
    "src/motionstereo/io/ply.py::_parse_header: C901",
    "src/motionstereo/pipeline/monocular.py::PipelineConfig.__post_init__: C901",
    "src/motionstereo/reconstruct/model_files.py::build_object_models: PLR0913",
    "src/motionstereo/reconstruct/model_files.py::_build_object_models: PLR0913",
    "src/motionstereo/segment/onnx.py::OnnxSegmenter.__init__: PLR0913",
    "src/motionstereo/segment/threshold.py::ThresholdSegmenter.__init__: PLR0913",
    "src/motionstereo/stereo/refine.py::_fill_kernel: C901",
    "src/motionstereo/stereo/_kernels.py::_sweep: C901",
    "src/motionstereo/stereo/_kernels.py::_isweep: C901",
    "src/motionstereo/stereo/_kernels.py::_isweep: PLR0913",
    "src/motionstereo/stereo/zbontar.py::_path: PLR0913",
    "src/motionstereo/synth/clip.py::render_clip: C901",
}
RUFF_RULES = ("C901", "PLR0913")


def _functions(path: Path) -> list[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]]:
    """Every function in ``path`` (nested ones too) with its qualified name."""
    found: list[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                found.append((prefix + child.name, child))
                visit(child, f"{prefix}{child.name}.<locals>.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(path.read_text(), str(path)), "")
    return found


def _is_numba_kernel(func: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    for dec in func.decorator_list:
        target = dec.func if isinstance(dec, ast.Call) else dec
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name in NUMBA_DECORATORS:
            return True
    return False


def _sources() -> list[Path]:
    return sorted(p for folder in CHECKED for p in (ROOT / folder).rglob("*.py"))


def _key(path: Path, qualname: str) -> str:
    return f"{path.relative_to(ROOT).as_posix()}::{qualname}"


@functools.cache
def long_functions() -> dict[str, int]:
    """``path::qualname`` -> lines, of each function over the limit outside numba kernels."""
    return {_key(path, name): func.end_lineno - func.lineno + 1
            for path in _sources() for name, func in _functions(path)
            if func.end_lineno - func.lineno + 1 > MAX_FUNCTION_LINES
            and not _is_numba_kernel(func)}


def test_no_function_over_the_line_limit() -> None:
    new = {key: n for key, n in long_functions().items() if key not in KNOWN_LONG_FUNCTIONS}
    assert not new, (f"functions over {MAX_FUNCTION_LINES} lines (split them): "
                     + ", ".join(f"{key} ({n} lines)" for key, n in sorted(new.items())))


def test_the_known_long_functions_are_still_long() -> None:
    """A function that fits (or is gone) leaves ``KNOWN_LONG_FUNCTIONS``."""
    mended = sorted(KNOWN_LONG_FUNCTIONS - set(long_functions()))
    assert not mended, f"remove from KNOWN_LONG_FUNCTIONS in tests/test_code_size.py: {mended}"


def test_the_line_limit_sees_methods_and_skips_kernels(tmp_path: Path) -> None:
    body = [f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES)]
    src = tmp_path / "m.py"
    src.write_text("\n".join(["import numba", "class A:", "    def f(self):",
                              *("    " + line for line in body),
                              "@numba.njit(cache=True)", "def k():", *body,
                              "def g():", *body[:-1]]) + "\n")
    sizes = {name: (func.end_lineno - func.lineno + 1, _is_numba_kernel(func))
             for name, func in _functions(src)}
    assert sizes == {"A.f": (MAX_FUNCTION_LINES + 1, False),
                     "k": (MAX_FUNCTION_LINES + 1, True),
                     "g": (MAX_FUNCTION_LINES, False)}


def _ruff_settings() -> tuple[dict, dict[str, list[str]]]:
    lint = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["ruff"]["lint"]
    return lint, lint.get("per-file-ignores", {})


def ruff_offenders() -> set[str]:
    """``path::qualname: rule`` of every C901/PLR0913 offender, per-file-ignores not applied."""
    ruff = pytest.importorskip("ruff.__main__", reason="ruff (the test extra) is not installed")
    lint, _ = _ruff_settings()
    for rule in RUFF_RULES:
        assert rule in lint["select"], f"pyproject.toml's ruff select lacks {rule}"
    cmd = [ruff.find_ruff_bin(), "check", "--isolated", "--select", ",".join(RUFF_RULES),
           "--config", f"lint.mccabe.max-complexity={lint['mccabe']['max-complexity']}",
           "--config", f"lint.pylint.max-args={lint['pylint']['max-args']}",
           "--output-format", "json", "--exit-zero", *CHECKED]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True)
    found = set()
    for item in json.loads(done.stdout):
        path = Path(item["filename"])
        row = item["location"]["row"]
        names = [name for name, func in _functions(path) if func.lineno == row]
        assert names, f"{path}:{row}: {item['code']} is not on a def line"
        found.add(f"{_key(path, names[-1])}: {item['code']}")
    return found


def test_ruff_offenders_are_the_known_ones() -> None:
    found = ruff_offenders()
    new, mended = sorted(found - KNOWN_RUFF_OFFENDERS), sorted(KNOWN_RUFF_OFFENDERS - found)
    assert not new and not mended, "\n".join(
        ([f"too complex or too many parameters (split or group them): {new}"] if new else [])
        + ([f"remove from KNOWN_RUFF_OFFENDERS in tests/test_code_size.py: {mended}"]
           if mended else []))


def test_per_file_ignores_are_exactly_the_known_offenders_files() -> None:
    _, ignores = _ruff_settings()
    listed = {(path, rule) for path, rules in ignores.items() for rule in rules
              if rule in RUFF_RULES}
    needed = {(entry.split("::")[0], entry.rsplit(": ", 1)[1]) for entry in KNOWN_RUFF_OFFENDERS}
    assert not listed - needed, (
        "remove from [tool.ruff.lint.per-file-ignores] in pyproject.toml: "
        f"{sorted(listed - needed)}")
    assert not needed - listed, f"per-file-ignores lack {sorted(needed - listed)}"
