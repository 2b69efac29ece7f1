"""Who may import whom: the package's layers, read from the source (every import, also those
inside functions).

A module may import from a lower layer only (and from its own package). Command-line modules
(``cli.py``, ``cli_*.py``) form the top layer and may import any library module, but not
another package's command module. The renderer (``synth``) is for tests, evaluation and the demo: no
production stage may depend on it. ``KNOWN_BACK_EDGES`` lists the edges that break these rules
today (issue 14); it may only shrink.
"""

from __future__ import annotations

import ast
from pathlib import Path

import motionstereo

SRC = Path(motionstereo.__file__).parent

#: layer of each top-level package or module (lower imports nothing higher)
LAYERS: dict[str, int] = {
    "errors": 0,
    "cli_types": 1, "log": 1, "io": 1,
    "camera": 2, "video": 2, "segment": 2,
    "belt": 3, "stereo": 3,
    "motion": 4,
    "reconstruct": 5, "synth": 5,
    "pipeline": 6, "evaluate": 6,
    "api": 7, "report": 7, "export": 7, "batch": 7,
    "__init__": 8,
}
#: the front door: these may use one another
FRONT = {"api", "report", "export", "batch"}
#: shared command-line helpers any command module may use
CLI_HELPERS = {"motionstereo.cli_types", "motionstereo.video.cli_options", "motionstereo.log",
               "motionstereo.cli"}
#: who may import the renderer
MAY_USE_SYNTH = {"evaluate", "synth"}

#: (importing file, imported module) edges that break the rules today; may only shrink
KNOWN_BACK_EDGES: set[tuple[str, str]] = set()


def _is_cli(rel: Path) -> bool:
    return rel.name in ("cli.py", "__main__.py") or rel.name.startswith("cli_")


def _imports(path: Path) -> set[str]:
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return {m for m in found if m.startswith("motionstereo.")}


def _broken_rule(rel: Path, module: str) -> str | None:
    """Why ``rel`` may not import ``module``; None when it may."""
    own = rel.parts[0] if len(rel.parts) > 1 else rel.stem
    target = module.split(".")[1]
    target_is_cli = _is_cli(Path(module.replace(".", "/") + ".py"))
    if target == "synth" and own not in MAY_USE_SYNTH and not _is_cli(rel):
        return "production code depends on the renderer"
    if _is_cli(rel):
        if target_is_cli and module not in CLI_HELPERS and target != own:
            return "a command module imports another package's command module"
        return None
    if target == own:
        return None
    if target_is_cli and module not in CLI_HELPERS - {"motionstereo.cli"}:
        return "a library module imports a command module"
    if own not in LAYERS or target not in LAYERS:
        return f"{own if own not in LAYERS else target!r} has no layer in tests/test_layers.py"
    if LAYERS[target] < LAYERS[own] or (own in FRONT and target in FRONT):
        return None
    return f"layer {LAYERS[own]} ({own}) imports layer {LAYERS[target]} ({target})"


def test_no_lower_layer_imports_a_higher_one() -> None:
    broken = {}
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC)
        for module in _imports(path):
            why = _broken_rule(rel, module)
            if why and (rel.as_posix(), module) not in KNOWN_BACK_EDGES:
                broken[f"{rel.as_posix()} -> {module}"] = why
    assert not broken, "\n".join(f"{edge}: {why}" for edge, why in broken.items())


def test_the_known_back_edges_still_exist() -> None:
    """A mended edge leaves the list (so it cannot come back unnoticed)."""
    mended = {edge for edge in KNOWN_BACK_EDGES
              if not (SRC / edge[0]).is_file() or edge[1] not in _imports(SRC / edge[0])
              or _broken_rule(Path(edge[0]), edge[1]) is None}
    assert not mended, f"remove from KNOWN_BACK_EDGES: {sorted(mended)}"


def test_the_rules_catch_a_back_edge() -> None:
    assert _broken_rule(Path("belt/rolling_shutter.py"), "motionstereo.motion.phase")
    assert _broken_rule(Path("stereo/matcher.py"), "motionstereo.pipeline.products")
    assert _broken_rule(Path("pipeline/run.py"), "motionstereo.synth.truth")
    assert _broken_rule(Path("pipeline/run.py"), "motionstereo.reconstruct.cli")
    assert _broken_rule(Path("pipeline/cli.py"), "motionstereo.motion.measure") is None
    assert _broken_rule(Path("motion/cli.py"), "motionstereo.cli_types") is None


def test_no_test_imports_a_conftest_by_name() -> None:
    """``from conftest import`` finds whichever conftest module came first in the run (the
    whole suite then fails to collect): shared helpers live in importable modules."""
    tests = Path(__file__).parent
    offenders = [str(p.relative_to(tests)) for p in tests.rglob("*.py")
                 if "conftest" in _imported_names(p)]
    assert not offenders, offenders


def test_no_test_edits_sys_path() -> None:
    """Helpers are ``tests.helpers.*`` modules (``pythonpath`` in ``pyproject.toml``): a test
    folder that puts itself on ``sys.path`` makes its module names collide with another's."""
    tests = Path(__file__).parent
    offenders = sorted(
        f"{p.relative_to(tests)}:{node.lineno}" for p in tests.rglob("*.py")
        for node in ast.walk(ast.parse(p.read_text(), str(p)))
        if isinstance(node, ast.Attribute) and node.attr == "path"
        and isinstance(node.value, ast.Name) and node.value.id == "sys")
    assert not offenders, offenders


def _imported_names(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names
