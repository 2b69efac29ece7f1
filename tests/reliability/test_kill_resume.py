"""A run killed with SIGKILL at random moments, then rerun, ends with the products of a clean
run: byte for byte, except the fields that record how long things took."""

from __future__ import annotations

import csv
import io
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

from tests.helpers.reliability_clips import calibrated_clip

#: fields that hold durations (or what is made from them), left out of the comparison
_TIMING_KEYS = {"match_s", "timings_s", "elapsed_s"}


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return calibrated_clip(tmp_path_factory.mktemp("kill"), 8)


def _command(clip: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "motionstereo", "run", str(clip / "clip.mp4"), "--camera",
            str(clip / "camera.yaml"), "--belt", str(clip / "belt.yaml"), "--out", str(out)]


def _without_timings(value: object) -> object:
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in _TIMING_KEYS}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def _comparable(path: Path, relative: str) -> object:
    """A product's content as compared: its bytes, or for the files that record timings
    their content without them."""
    data = path.read_bytes()
    if relative == "pairs.csv":
        rows = list(csv.DictReader(io.StringIO(data.decode())))
        return [{k: v for k, v in row.items() if k not in _TIMING_KEYS} for row in rows]
    if relative.startswith("pairs/") and relative.endswith(".json"):
        return _without_timings(json.loads(data))
    if relative == "summary.json":
        summary = json.loads(data)
        # what this run did, not what the folder holds: differs after a resume by design
        for key in ("timings_s", "pairs_matched_this_run", "workers"):
            summary.pop(key, None)
        summary["config"] = summary.get("config")
        return _without_timings(summary)
    if relative == "models/manifest.json":
        return json.loads(data)["settings"]  # its "run" digest hashes the summary's timings
    if relative == "report.html":  # the page names its folder (and holds no timings)
        return data.replace(str(path.parent.resolve()).encode(), b"OUT")
    return data


def _products(out: Path) -> dict[str, object]:
    return {str(p.relative_to(out)): _comparable(p, str(p.relative_to(out)))
            for p in sorted(out.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_killed_at_six_random_moments_then_rerun_gives_the_clean_products(
    clip: Path, tmp_path: Path,
) -> None:
    """One random moment in each sixth of a clean run's duration (stratified, so start-up,
    matching, the last pairs and the models are all hit, as ten uniform draws did at nearly
    twice the cost)."""
    clean = tmp_path / "clean"
    started = time.perf_counter()
    subprocess.run(_command(clip, clean), check=True, capture_output=True)
    duration_s = time.perf_counter() - started
    want = _products(clean)
    rng = random.Random(20261219)
    killed = 0
    trials = 6
    for trial in range(trials):
        out = tmp_path / f"killed-{trial}"
        moment_s = (trial + rng.uniform(0.05, 0.95)) / trials * duration_s
        for _attempt in range(4):  # a run that ended before its moment: an earlier one
            process = subprocess.Popen(_command(clip, out), stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL)
            time.sleep(moment_s)
            alive = process.poll() is None
            if alive:
                os.kill(process.pid, signal.SIGKILL)
            process.wait()
            if alive:
                killed += 1
                break
            shutil.rmtree(out)
            moment_s *= 0.5
        summary = out / "summary.json"
        if summary.is_file():  # what a killed run left must not look finished
            state = json.loads(summary.read_text())
            if state.get("complete"):
                assert state.get("models") == "done"
                assert (out / "models" / "manifest.json").is_file()
        final = subprocess.run(_command(clip, out), capture_output=True, text=True)
        assert final.returncode == 0, final.stderr
        assert not list(out.rglob("*.part")) and not (out / ".lock").exists()
        got = _products(out)
        assert sorted(got) == sorted(want), trial
        differing = [name for name in want if got[name] != want[name]]
        assert not differing, (trial, differing)
        assert json.loads(summary.read_text())["models"] == "done"
    assert killed == trials


@pytest.mark.slow
def test_a_full_disk_stops_the_run_in_one_line_and_leaves_no_half_file(
    clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The disk fills up part-way (every write past a byte budget writes half its data and
    fails with ENOSPC, as a full disk does): one line naming the file and the cause, no
    ``.part`` or truncated product, nothing that looks finished; with space again the rerun
    completes to the clean products."""
    import errno

    import motionstereo.io.atomic as atomic
    from motionstereo.cli import main

    clean = tmp_path / "clean"
    assert main(_command(clip, clean)[3:] + ["--no-models"]) == 0
    budget = {"left": sum(p.stat().st_size for p in clean.rglob("*") if p.is_file()) // 3}
    real_write = atomic._write

    def filling_disk(path: Path, data: bytes) -> None:
        if len(data) > budget["left"]:
            with open(path, "wb") as fh:
                fh.write(data[: len(data) // 2])
            # as write(2) reports it: no file name (the one line must still name the file)
            raise OSError(errno.ENOSPC, "No space left on device")
        budget["left"] -= len(data)
        real_write(path, data)

    out = tmp_path / "full"
    capsys.readouterr()
    monkeypatch.setattr(atomic, "_write", filling_disk)
    assert main(_command(clip, out)[3:] + ["--no-models"]) == 1
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and "disk is full" in lines[0] and str(out) in lines[0], err
    assert "Traceback" not in err
    assert not list(out.rglob("*.part"))
    assert not (out / "summary.json").exists()
    for product in out.rglob("*.png"):  # whatever landed is whole
        assert cv2.imread(str(product), cv2.IMREAD_UNCHANGED) is not None, product
    monkeypatch.setattr(atomic, "_write", real_write)
    assert main(_command(clip, out)[3:] + ["--no-models"]) == 0
    got, want = _products(out), _products(clean)
    assert sorted(got) == sorted(want)
    assert not [name for name in want if got[name] != want[name]]
