"""``motionstereo --help`` lists every command without importing any command's module (issue
18: it imported all of them, OpenCV, numba and Open3D among them, 1.9 s on an idle machine);
a command's own module is imported when that command runs.

Each check runs the command line in a fresh interpreter and looks at its ``sys.modules``: a
behaviour test (what is loaded), not a timing test.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from motionstereo.cli import COMMANDS

HEAVY = ("numba", "cv2", "open3d", "scipy", "onnxruntime", "av", "pandas")

_PROBE = """
import contextlib, io, json, sys
from motionstereo.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
    try:
        code = main(sys.argv[1:])
    except SystemExit as exc:
        code = exc.code
print(json.dumps({"code": code, "help": out.getvalue(), "modules": sorted(sys.modules)}))
"""


def _probe(*argv: str) -> dict:
    src = Path(__file__).resolve().parents[2] / "src"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(src), *filter(None, [os.environ.get("PYTHONPATH")])])}
    done = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True,
                          text=True, env=env, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("argv", [["--help"], []])
def test_top_level_help_lists_every_command_and_imports_none(argv: list[str]) -> None:
    probe = _probe(*argv)
    assert probe["code"] in (0, 2)  # --help exits 0, a bare command prints it and returns 2
    text = " ".join(probe["help"].split())  # argparse wraps long summaries
    for name, (module_name, summary) in COMMANDS.items():
        assert name in text and " ".join(summary.split()) in text, name
        assert module_name not in probe["modules"], f"{module_name} imported by --help"
    heavy = [m for m in HEAVY if m in probe["modules"]]
    assert not heavy, f"motionstereo --help imported {heavy}"


def test_a_command_imports_its_own_module_only() -> None:
    probe = _probe("synth", "--help")
    assert probe["code"] == 0
    assert "--frames" in probe["help"]  # the command's own arguments are there
    assert COMMANDS["synth"][0] in probe["modules"]
    others = [m for name, (m, _) in COMMANDS.items() if name != "synth" and m in probe["modules"]]
    assert not others, f"motionstereo synth --help imported {others}"
