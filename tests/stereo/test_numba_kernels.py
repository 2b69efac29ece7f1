"""Static checks of the numba kernels of ``src/`` (read from the source, nothing compiled).

Numba's on-disk cache of a kernel is keyed on the kernel's own file only: a kernel that calls a
jitted function of another file keeps running the callee's old machine code after the callee's
file is edited. Every numba call chain therefore lives in one module (``stereo/_kernels.py``,
``stereo/cost/_kernels.py``). And ``fastmath`` lets LLVM assume that no value is NaN or inf, so
a fastmath kernel may not test for them, nor hold them.
"""

from __future__ import annotations

import ast
import functools
from dataclasses import dataclass, field
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
#: decorators that make numba-compiled code (``numba.njit``, ``nb.jit(...)``, ``@intrinsic``...)
JIT_DECORATORS = {"njit", "jit", "intrinsic", "vectorize", "guvectorize", "cfunc", "stencil"}
NAN_TESTS = {"isnan", "isinf", "isfinite"}
NAN_NAMES = {"nan", "NaN", "NAN", "inf", "Inf", "infty", "PINF", "NINF"}


@dataclass
class Kernel:
    module: str
    name: str
    node: ast.FunctionDef
    fastmath: bool
    inline: bool


@dataclass
class Module:
    name: str
    path: Path
    tree: ast.Module
    kernels: dict[str, Kernel] = field(default_factory=dict)
    #: local name -> (module, attribute) of ``from module import attribute as name``
    imported: dict[str, tuple[str, str]] = field(default_factory=dict)
    #: local name -> module of ``import module as name`` / ``from package import module``
    modules: dict[str, str] = field(default_factory=dict)


def _decorator_info(dec: ast.expr) -> tuple[str | None, dict[str, ast.expr]]:
    call = dec if isinstance(dec, ast.Call) else None
    target = call.func if call else dec
    name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", None)
    return name, {k.arg: k.value for k in call.keywords if k.arg} if call else {}


def _truthy(node: ast.expr | None) -> bool:
    if node is None:
        return False
    if isinstance(node, ast.Constant):
        return bool(node.value) and node.value != "never"
    return True  # a set of flags, or anything not a literal False


def parse_module(name: str, path: Path, source: str | None = None) -> Module:
    """The kernels and imports of one module (``source`` overrides the file, for tests)."""
    tree = ast.parse(path.read_text() if source is None else source, filename=str(path))
    mod = Module(name, path, tree)
    package = name.rsplit(".", 1)[0] if path.name != "__init__.py" else name
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            for a in node.names:
                mod.imported[a.asname or a.name] = (base, a.name)
        elif isinstance(node, ast.Import):
            for a in node.names:
                top = a.name.split(".")[0]
                mod.modules[a.asname or top] = a.name if a.asname else top
        elif isinstance(node, ast.FunctionDef):
            for dec in node.decorator_list:
                dname, kw = _decorator_info(dec)
                if dname in JIT_DECORATORS:
                    mod.kernels[node.name] = Kernel(
                        name, node.name, node, _truthy(kw.get("fastmath")),
                        _truthy(kw.get("inline")),
                    )
    return mod


@functools.cache
def load_modules(root: Path = SRC) -> dict[str, Module]:
    out = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        name = ".".join(parts)
        out[name] = parse_module(name, path)
    return out


def _resolve(mods: dict[str, Module], module: str, name: str, seen=()) -> Kernel | None:
    """The kernel ``name`` of ``module`` denotes, following re-exports."""
    if (module, name) in seen or module not in mods:
        return None
    mod = mods[module]
    if name in mod.kernels:
        return mod.kernels[name]
    if name in mod.imported:
        src_mod, attr = mod.imported[name]
        if f"{src_mod}.{attr}" in mods:  # ``from package import module``
            return None
        return _resolve(mods, src_mod, attr, (*seen, (module, name)))
    return None


def foreign_kernel_uses(mods: dict[str, Module]) -> list[str]:
    """``module.kernel -> other.kernel`` for every kernel using a kernel of another file."""
    found = []
    for mod in mods.values():
        for k in mod.kernels.values():
            for node in ast.walk(k.node):
                target = None
                if isinstance(node, ast.Name) and node.id in mod.imported:
                    target = _resolve(mods, *mod.imported[node.id])
                elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                    alias = node.value.id
                    other = mod.modules.get(alias)
                    if other is None and alias in mod.imported:
                        other = ".".join(mod.imported[alias])
                    if other is not None:
                        target = _resolve(mods, other, node.attr)
                if target is not None and target.module != mod.name:
                    found.append(f"{mod.name}.{k.name} -> {target.module}.{target.name}")
    return sorted(set(found))


def _nan_tests(node: ast.AST) -> list[str]:
    hits = []
    for n in ast.walk(node):
        if isinstance(n, ast.Call):
            f = n.func
            fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if fname in NAN_TESTS:
                hits.append(f"{fname}() at line {n.lineno}")
        elif isinstance(n, (ast.Name, ast.Attribute)):
            name = n.attr if isinstance(n, ast.Attribute) else n.id
            if name in NAN_NAMES:
                hits.append(f"use of {name} at line {n.lineno}")
        if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "float" and n.args:
            arg = n.args[0]
            if isinstance(arg, ast.Constant) and str(arg.value).lower().lstrip("+-") in {
                "nan", "inf", "infinity"
            }:
                hits.append(f"use of float({arg.value!r}) at line {n.lineno}")
        if isinstance(n, ast.Compare):
            dumps = [ast.dump(o) for o in (n.left, *n.comparators)]
            if len(dumps) != len(set(dumps)):
                hits.append(f"self-comparison (x != x) at line {n.lineno}")
    return hits


def fastmath_nan_tests(mods: dict[str, Module]) -> list[str]:
    """``module.kernel: what`` for every fastmath kernel testing or using NaN/inf, itself or in a
    same-module ``inline="always"`` helper (inlined code takes the caller's flags)."""
    found = []
    for mod in mods.values():
        for k in mod.kernels.values():
            if not k.fastmath:
                continue
            bodies = [k.node]
            for n in ast.walk(k.node):
                if isinstance(n, ast.Name) and n.id in mod.kernels and mod.kernels[n.id].inline:
                    bodies.append(mod.kernels[n.id].node)
            for body in bodies:
                for hit in _nan_tests(body):
                    found.append(f"{mod.name}.{k.name}: {body.name} {hit}")
    return sorted(set(found))


#: known cross-file chains (none since ``reproject_rays`` moved into ``reconstruct/reproject``
#: beside the helper it inlines); a new one fails the test
KNOWN_CROSS_FILE: list[str] = []


# ---------------------------------------------------------------------------- the checks
def test_no_numba_kernel_calls_a_kernel_of_another_file() -> None:
    mods = load_modules()
    assert sum(len(m.kernels) for m in mods.values()) > 50, "the kernels of src/ were not found"
    assert foreign_kernel_uses(mods) == KNOWN_CROSS_FILE


def test_no_fastmath_kernel_tests_nan() -> None:
    assert fastmath_nan_tests(load_modules()) == []


# ---------------------------------------------------------------------------- the checkers
def _fake(tmp_path: Path, files: dict[str, str]) -> dict[str, Module]:
    for rel, text in files.items():
        p = tmp_path / "pkg" / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return load_modules(tmp_path)


KERNEL_A = "import numba as nb\n\n@nb.njit(cache=True)\ndef helper(x):\n    return x + 1\n"


@pytest.mark.parametrize(
    "caller",
    [
        "from pkg.a import helper\n\n@nb.njit\ndef k(x):\n    return helper(x)\n",
        "from pkg.a import helper as h\n\n@nb.njit(cache=True)\ndef k(x):\n    return h(x)\n",
        "from pkg import a\n\n@nb.njit(cache=True)\ndef k(x):\n    return a.helper(x)\n",
        "import pkg.a as a\n\n@nb.jit(nopython=True)\ndef k(x):\n    return a.helper(x)\n",
        "from pkg.r import helper\n\n@nb.njit\ndef k(x):\n    return helper(x)\n",  # re-export
        "from .a import helper\n\n@nb.njit\ndef k(x):\n    return helper(x)\n",  # relative
    ],
)
def test_cross_file_kernel_call_is_found(tmp_path: Path, caller: str) -> None:
    mods = _fake(
        tmp_path,
        {
            "__init__.py": "",
            "a.py": KERNEL_A,
            "r.py": "from pkg.a import helper  # noqa\n",
            "b.py": "import numba as nb\n" + caller,
        },
    )
    assert foreign_kernel_uses(mods) == ["pkg.b.k -> pkg.a.helper"]


def test_same_file_and_python_callers_are_not_flagged(tmp_path: Path) -> None:
    mods = _fake(
        tmp_path,
        {
            "__init__.py": "",
            "a.py": KERNEL_A + "\n@nb.njit\ndef k(x):\n    return helper(x)\n",
            "b.py": "from pkg.a import helper\n\ndef py(x):\n    return helper(x)\n",
        },
    )
    assert foreign_kernel_uses(mods) == []


@pytest.mark.parametrize(
    ("body", "what"),
    [
        ("if math.isnan(x):\n        return 0.0", "isnan()"),
        ("if np.isfinite(x):\n        return 0.0", "isfinite()"),
        ("if x == np.inf:\n        return 0.0", "use of inf"),
        ("y = math.inf\n    x = min(x, y)", "use of inf"),
        ("if x != x:\n        return 0.0", "self-comparison"),
        ("if x < float('nan'):\n        return 0.0", "use of float('nan')"),
        ("return inl(x)", "isnan()"),  # in an inlined helper
    ],
)
def test_fastmath_nan_test_is_found(tmp_path: Path, body: str, what: str) -> None:
    src = (
        "import math\nimport numba as nb\nimport numpy as np\n\n"
        "@nb.njit(inline='always')\ndef inl(x):\n    return 1.0 if math.isnan(x) else x\n\n"
        f"@nb.njit(cache=True, fastmath=True)\ndef k(x):\n    {body}\n    return x\n"
    )
    hits = fastmath_nan_tests(_fake(tmp_path, {"__init__.py": "", "m.py": src}))
    assert len(hits) == 1 and hits[0].startswith("pkg.m.k:") and what in hits[0], hits


def test_nan_test_without_fastmath_is_allowed(tmp_path: Path) -> None:
    src = (
        "import math\nimport numba as nb\n\n"
        "@nb.njit(cache=True, fastmath=False)\ndef k(x):\n    return 0.0 if math.isnan(x) else x\n"
        "\n@nb.njit(fastmath=True)\ndef f(x):\n    return x * 2.0\n"
    )
    assert fastmath_nan_tests(_fake(tmp_path, {"__init__.py": "", "m.py": src})) == []
