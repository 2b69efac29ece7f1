"""``motionstereo batch``: clips run locally and on a Dask LocalCluster pool to the same
tables, which hold each clip's own rows; reruns skip finished clips; failures are reported
with their reason; one batch at a time per root."""

from __future__ import annotations

import csv
import json
import os
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from motionstereo.batch import run_batch
from motionstereo.batch.tasks import reset_peak_rss, rss_mb
from motionstereo.errors import InputError
from tests.helpers.batch_manifests import write_manifest

#: fast runs: three pairs a clip, no clouds
SETTINGS = {"max_pairs": 3, "clouds": "none"}


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _status(root: Path) -> dict[str, dict[str, str]]:
    return {r["clip_id"]: r for r in _rows(root / "batch.csv")}


@pytest.fixture(scope="module")
def manifest(clips: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_manifest(tmp_path_factory.mktemp("manifest") / "manifest.csv", clips)


@pytest.fixture(scope="module")
def local_root(manifest: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The three clips on two local worker processes."""
    root = tmp_path_factory.mktemp("local") / "root"
    result = run_batch(manifest, root, workers=2, settings=SETTINGS)
    assert result.counts == {"done": 3}, [s.reason for s in result.statuses]
    return root


@pytest.mark.slow
def test_the_batch_status_says_what_each_clip_made(local_root: Path) -> None:
    status = _status(local_root)
    assert list(status) == ["a", "b", "c"]
    for clip_id, row in status.items():
        summary = json.loads((local_root / clip_id / "summary.json").read_text())
        assert row["status"] == "done" and row["reason"] == ""
        assert summary["complete"] and summary["models"] == "done"
        # no clip report without --report (a batch wrote each clip's before 2026-12-21)
        assert not (local_root / clip_id / "report.html").exists()
        assert int(row["pairs"]) == summary["pairs"] == 3
        assert int(row["objects"]) == summary["objects_found"]
        assert int(row["tracks"]) == len(_rows(local_root / clip_id / "tracks.csv"))
        assert float(row["duration_s"]) > 0 and row["tries"] == "1"
        assert row["worker"].startswith("pid ")
        # a worker's peak memory during the clip: more than an idle interpreter, far less
        # than the machine
        assert 80 < float(row["peak_rss_mb"]) < 4000
    assert int(status["a"]["objects"]) == 6  # its two first objects in each of 3 pairs


def test_pooled_tables_hold_each_clips_rows_with_its_id_metadata_and_times(
        local_root: Path) -> None:
    objects = _rows(local_root / "objects.csv")
    tracks = _rows(local_root / "tracks.csv")
    assert list(objects[0])[:6] == ["clip_id", "vessel", "haul", "clip_t_s", "time", "pair"]
    start = datetime(2026, 3, 1, 6, 12, tzinfo=UTC)
    for haul, clip_id in enumerate(("a", "b", "c"), start=1):
        own_objects = _rows(local_root / clip_id / "objects.csv")
        own_tracks = _rows(local_root / clip_id / "tracks.csv")
        times = {r["frame"]: r["t_s"] for r in _rows(local_root / clip_id / "frames.csv")}
        pooled = [r for r in objects if r["clip_id"] == clip_id]
        assert len(pooled) == len(own_objects) > 0
        for got, want in zip(pooled, own_objects, strict=True):
            assert {k: got[k] for k in want} == want  # the run's values as written
            assert got["vessel"] == "Northern Star" and got["haul"] == str(haul)
            assert got["clip_t_s"] == times[want["left_frame"]]
            if clip_id == "a":  # the clip with a start time
                assert datetime.fromisoformat(got["time"]) == start + timedelta(
                    seconds=float(got["clip_t_s"]))
            else:
                assert got["time"] == ""
        pooled_tracks = [r for r in tracks if r["clip_id"] == clip_id]
        assert [{k: r[k] for k in own_tracks[0]} for r in pooled_tracks] == own_tracks
        for row in pooled_tracks:
            assert row["first_t_s"] == times[row["first_frame"]]
            assert row["last_t_s"] == times[row["last_frame"]]
    assert not (local_root / "objects.parquet").exists()  # pyarrow is not installed here


@pytest.mark.slow
def test_a_dask_local_cluster_gives_the_same_pooled_tables(manifest: Path, local_root: Path,
                                                           tmp_path: Path) -> None:
    import distributed  # the batch extra
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        result = run_batch(manifest, tmp_path / "dask", settings=SETTINGS,
                           scheduler=cluster.scheduler_address)
    assert result.counts == {"done": 3}, [s.reason for s in result.statuses]
    assert result.executor.startswith("Dask cluster at tcp://")
    for name in ("tracks.csv", "objects.csv"):
        assert (tmp_path / "dask" / name).read_text() == (local_root / name).read_text()
    status = _status(tmp_path / "dask")
    assert all(r["worker"].startswith("tcp://") for r in status.values())
    assert all(float(r["peak_rss_mb"]) > 80 for r in status.values())


def test_a_rerun_skips_the_finished_clips(manifest: Path, local_root: Path) -> None:
    before = {p: p.stat().st_mtime_ns for p in (local_root / "a").rglob("*.json")}
    result = run_batch(manifest, local_root, workers=2, settings=SETTINGS)
    assert result.counts == {"done": 3}
    assert result.executor == ""  # nothing had to run: no worker was even started
    assert {p: p.stat().st_mtime_ns for p in (local_root / "a").rglob("*.json")} == before
    assert all(r["note"].startswith("finished by an earlier batch")
               for r in _status(local_root).values())


@pytest.mark.slow
def test_a_failed_clip_is_reported_with_its_reason_and_retried_only_when_asked(
        clips: dict[str, Path], tmp_path: Path) -> None:
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "clip.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + os.urandom(2000))
    for name in ("camera.yaml", "belt.yaml"):
        (broken / name).write_bytes((clips["b"] / name).read_bytes())
    manifest = write_manifest(tmp_path / "m.csv", {"b": clips["b"], "broken": broken})
    root = tmp_path / "root"
    result = run_batch(manifest, root, workers=1, settings=SETTINGS)
    assert result.counts == {"done": 1, "failed": 1}
    failed = _status(root)["broken"]
    assert failed["status"] == "failed"
    assert "not a readable video" in failed["reason"] and "\n" not in failed["reason"]
    assert str(broken / "clip.mp4") in failed["reason"]
    assert "Traceback" in (root / "broken" / "batch_error.txt").read_text()
    assert {r["clip_id"] for r in _rows(root / "objects.csv")} == {"b"}
    again = run_batch(manifest, root, workers=1, settings=SETTINGS)
    assert again.counts == {"done": 1, "failed": 1} and again.executor == ""  # not run
    assert "--retry-failed" in _status(root)["broken"]["note"]
    # retried when asked; b, with another setting now, is not the run in its folder: it runs
    retried = run_batch(manifest, root, workers=1, settings={**SETTINGS, "max_pairs": 2},
                        retry_failed=True)
    assert retried.executor and retried.counts == {"done": 1, "failed": 1}
    status = _status(root)
    assert status["broken"]["tries"] == "1" and "not a readable video" in status["broken"][
        "reason"]
    assert status["b"]["pairs"] == "2" and len(_rows(root / "b" / "pairs.csv")) == 2
    assert status["b"]["note"] == ""  # made by this batch


def test_a_second_batch_on_the_same_root_is_refused(manifest: Path, tmp_path: Path) -> None:
    from motionstereo.io.lock import output_lock

    root = tmp_path / "root"
    with output_lock(root, command="batch"):
        with pytest.raises(InputError, match=r"another run is writing here \(batch pid "
                                             f"{os.getpid()}"):
            run_batch(manifest, root, workers=1, settings=SETTINGS)
    assert not (root / "batch.csv").exists()


def test_options_that_cannot_go_together(manifest: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="choose one executor: workers and scheduler"):
        run_batch(manifest, tmp_path / "x", workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(InputError, match="pair_stride or max_pairs cannot be split"):
        run_batch(manifest, tmp_path / "x", settings={"max_pairs": 3}, segment_frames=10)
    with pytest.raises(InputError, match="no Dask scheduler reachable"):
        run_batch(manifest, tmp_path / "x", scheduler="tcp://127.0.0.1:9")


def test_slurm_without_dask_jobqueue_says_what_to_install(manifest: Path, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "dask_jobqueue", None)  # as if not installed
    with pytest.raises(InputError, match="--cluster slurm needs dask-jobqueue, which is not "
                                         "installed: pip install dask-jobqueue"):
        run_batch(manifest, tmp_path / "x", cluster="slurm")


def test_the_jobqueue_cluster_gets_one_worker_process_per_clip_share() -> None:
    from motionstereo.batch.executors import jobqueue_cluster

    made: dict = {}

    class FakeCluster:
        def __init__(self, **options: object) -> None:
            made["options"] = options

        def scale(self, *, jobs: int) -> None:
            made["jobs"] = jobs

    jobqueue_cluster("slurm", jobs=3, cores=16, memory="32GB", threads_per_worker=4,
                     queue="short", account="fish", job_extra=("--gres=gpu:1",),
                     factory=FakeCluster)
    assert made == {"jobs": 3, "options": {
        "cores": 4, "processes": 4, "job_cpu": 16, "memory": "32GB", "walltime": "04:00:00",
        "job_extra_directives": ["--gres=gpu:1"], "queue": "short", "account": "fish"}}
    with pytest.raises(InputError, match="--cluster must be one of slurm, pbs"):
        jobqueue_cluster("sge", factory=FakeCluster)


@pytest.mark.parametrize(("kind", "books"), [("slurm", "#SBATCH --cpus-per-task=8"),
                                             ("pbs", "#PBS -l select=1:ncpus=8:mem=16GB")])
def test_the_job_script_books_the_cores_and_runs_single_threaded_workers(kind: str,
                                                                         books: str) -> None:
    import dask_jobqueue

    from motionstereo.batch.executors import jobqueue_cluster

    base = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}[kind]

    class NoSubmit(base):  # type: ignore[misc, valid-type]
        def scale(self, *args: object, **asked: object) -> None:  # nothing is submitted
            if asked:  # (the cluster's own start-up calls scale(0))
                self.asked = asked

    cluster = jobqueue_cluster(kind, jobs=2, cores=8, memory="16GB", threads_per_worker=2,
                               queue="compute", job_extra=("--constraint=avx2",),
                               factory=NoSubmit)
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert cluster.asked == {"jobs": 2}
    assert books in script and "--constraint=avx2" in script and "compute" in script
    assert "--nthreads 1" in script and "--nworkers 4" in script


def test_peak_memory_is_measured_per_task() -> None:
    import mmap

    assert reset_peak_rss()
    base = rss_mb(peak=True)
    # fresh anonymous pages, touched (a numpy array may reuse memory the process already
    # holds after earlier tests, which would not raise its resident size)
    size = 50 * 2**20
    block = mmap.mmap(-1, size)
    block.write(b"\x01" * size)
    assert rss_mb(peak=True) >= base + 45
    block.close()
    assert reset_peak_rss()
    assert rss_mb(peak=True) < base + 20  # the peak starts again from now


def test_objects_parquet_has_typed_columns(local_root: Path, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """pyarrow is not installed here: the frame handed to it is checked instead."""
    import pandas as pd

    from motionstereo.batch.results import write_parquet

    handed: dict[str, pd.DataFrame] = {}

    def to_parquet(self: pd.DataFrame, buffer: object, index: bool = True) -> None:
        assert index is False
        handed["frame"] = self.copy()
        buffer.write(b"PAR1")  # type: ignore[attr-defined]

    monkeypatch.setattr(pd.DataFrame, "to_parquet", to_parquet)
    write_parquet(local_root / "objects.csv", tmp_path / "objects.parquet",
                  text_columns=["clip_id", "vessel", "haul", "time"])
    frame, rows = handed["frame"], _rows(local_root / "objects.csv")
    assert (tmp_path / "objects.parquet").read_bytes() == b"PAR1"
    assert list(frame.columns) == list(rows[0]) and len(frame) == len(rows)
    assert frame["haul"].tolist() == [r["haul"] for r in rows]  # metadata stays text
    assert str(frame["pair"].dtype) == "Int64" and str(frame["track_id"].dtype) == "Int64"
    assert str(frame["whole_in_view"].dtype) == "boolean"
    assert frame["whole_in_view"].tolist() == [r["whole_in_view"] == "True" for r in rows]
    assert frame["length_mm"].tolist() == [float(r["length_mm"]) for r in rows]
    assert frame["clip_t_s"].tolist() == [float(r["clip_t_s"]) for r in rows]
