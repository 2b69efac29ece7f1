"""A 6-clip batch whose worker processes are SIGKILLed at random moments, and one whose batch
process itself is SIGKILLed and then rerun, pool to the tables of an uninterrupted batch,
byte for byte."""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from motionstereo.batch import run_batch
from motionstereo.batch.executors import LocalExecutor
from tests.helpers.batch_manifests import write_manifest

SETTINGS = {"max_pairs": 3, "clouds": "none"}
TABLES = ("tracks.csv", "objects.csv")


def _status(root: Path) -> dict[str, dict[str, str]]:
    with open(root / "batch.csv", newline="") as fh:
        return {r["clip_id"]: r for r in csv.DictReader(fh)}


def _alive(pid: int) -> bool:
    """A live process (a killed one that is not yet reaped, a zombie, is not)."""
    from motionstereo.io.lock import _alive as lock_sees_alive

    return lock_sees_alive(pid)



def _kill_once_running(process: subprocess.Popen, root: Path, after_s: float) -> bool:
    """SIGKILL a batch process ``after_s`` seconds after its ``batch.csv`` (rewritten whole
    at every change) first shows a clip running, whatever its start-up took; False when it
    had ended first."""
    deadline = time.monotonic() + 120.0
    while process.poll() is None and time.monotonic() < deadline:
        rows = _status(root) if (root / "batch.csv").exists() else {}
        if any(r["status"] == "running" for r in rows.values()):
            time.sleep(after_s)
            break
        time.sleep(0.02)
    alive = process.poll() is None
    if alive:
        os.kill(process.pid, signal.SIGKILL)
    process.wait()
    return alive

@pytest.mark.slow
def test_killed_workers_and_a_killed_batch_give_the_uninterrupted_tables(
        clips: dict[str, Path], tmp_path: Path) -> None:
    six = {f"{name}{n}": clips[name] for n in (1, 2) for name in "abc"}
    manifest = write_manifest(tmp_path / "six.csv", six)
    started = time.perf_counter()
    clean = run_batch(manifest, tmp_path / "clean", workers=2, settings=SETTINGS)
    clean_s = time.perf_counter() - started
    assert clean.counts == {"done": 6}
    want = {name: (tmp_path / "clean" / name).read_bytes() for name in TABLES}
    rng = random.Random(20261219)

    # 1. worker processes killed mid-clip: the batch runs their clips again, which resume
    executor = LocalExecutor(2, threads=1)
    killed: list[str] = []

    def killer() -> None:
        for _ in range(3):
            time.sleep(rng.uniform(0.5, 0.25 * clean_s))
            # a clip killed at each of its tries (3) fails, as it should: kill each at most
            # twice, so every clip must end done
            busy = {k: pid for k, pid in executor.pool.busy_pids().items()
                    if killed.count(k) < 2}
            if busy:
                key = rng.choice(sorted(busy))
                os.kill(busy[key], signal.SIGKILL)
                killed.append(key)

    thread = threading.Thread(target=killer)
    thread.start()
    try:
        result = run_batch(manifest, tmp_path / "killed", executor=executor, settings=SETTINGS)
    finally:
        thread.join()
        executor.close()
    assert len(killed) >= 2, killed
    assert result.counts == {"done": 6}, [s.reason for s in result.statuses]
    status = _status(tmp_path / "killed")
    assert any(int(status[key]["tries"]) > 1 for key in killed)
    for name in TABLES:
        assert (tmp_path / "killed" / name).read_bytes() == want[name], name

    # 2. the batch process killed (its workers end with it), then the same batch again
    root = tmp_path / "batch-killed"
    command = [sys.executable, "-m", "motionstereo", "batch", str(manifest), "--out", str(root),
               "--workers", "2", "--set", "max_pairs=3", "--set", "clouds=none"]
    for _attempt in range(4):
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        alive = _kill_once_running(process, root, rng.uniform(0.0, 0.3) * clean_s)
        if alive and any(r["status"] != "done" for r in _status(root).values()):
            break
    else:
        pytest.fail("the batch always ended before it could be killed")
    time.sleep(2.0)  # the workers' parent-death signal
    for lock in root.glob("*/.lock"):
        holder = json.loads(lock.read_text())
        assert not _alive(int(holder["pid"])), f"an orphaned worker holds {lock}"
    left = [k for k, r in _status(root).items() if r["status"] != "done"]
    assert left and all(_status(root)[k]["status"] in ("queued", "running") for k in left)
    rerun = run_batch(manifest, root, workers=2, settings=SETTINGS)
    assert rerun.counts == {"done": 6}, [s.reason for s in rerun.statuses]
    for name in TABLES:
        assert (root / name).read_bytes() == want[name], name
