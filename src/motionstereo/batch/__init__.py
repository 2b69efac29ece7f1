"""Many clips at once: ``motionstereo batch`` and :func:`run_batch`.

A batch takes a manifest or a folder of clips (:mod:`motionstereo.batch.manifest`) and
runs every clip into ``ROOT/<clip id>/`` with :func:`motionstereo.reconstruct`, the
library call of ``motionstereo run``, on local worker processes or a Dask cluster
(:mod:`motionstereo.batch.executors`). ``ROOT/batch.csv`` says where every clip stands and
why one failed; ``ROOT/tracks.csv`` and ``ROOT/objects.csv`` pool the finished clips' rows
with their clip id, metadata and times (:mod:`motionstereo.batch.results`). A long clip can
be split into overlapping segments that run on several workers and pool to the whole clip's
pairs (:mod:`motionstereo.batch.segments`).

A batch is resumable and idempotent: a clip whose run folder is complete with the same
clip, inputs and settings (the run's own ``summary.json`` and ``run_settings.json``) is not
run again; a clip that failed stays failed until ``retry_failed``; a worker killed mid-clip
leaves only whole products behind and its clip is run again (by this batch, or the next),
resuming from what was written. ``ROOT/.lock`` keeps a second batch out of the root.

Example:
    >>> from motionstereo.batch import run_batch
    >>> result = run_batch("manifest.csv", "archive-out", workers=4)
    >>> result.counts
    {'done': 11, 'failed': 1}
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from motionstereo.batch.executors import (
    DaskExecutor,
    Executor,
    LocalExecutor,
    default_workers,
    import_distributed,
    jobqueue_cluster,
)
from motionstereo.batch.manifest import ClipEntry, load_clips
from motionstereo.batch.pool import PoolEvent
from motionstereo.batch.results import (
    STATUS_FILE,
    ClipStatus,
    FinishedClip,
    read_status,
    write_pooled,
    write_status,
)
from motionstereo.batch.segments import (
    DEFAULT_OVERLAP_FRAMES,
    PLAN_FILE,
    Segment,
    check_seams,
    count_frames,
    merge_segments,
    plan_segments,
    retrack,
    track_rows,
)
from motionstereo.batch.tasks import Task
from motionstereo.errors import InputError
from motionstereo.io.atomic import write_json_atomic
from motionstereo.io.lock import output_lock
from motionstereo.pipeline._workers import available_cpus
from motionstereo.report import INSTALL_HINT, ReportUnavailableError, report_after_run
from motionstereo.report.batch import write_batch_report
from motionstereo.video.source import FolderTiming

__all__ = ["BatchResult", "ClipEntry", "load_clips", "run_batch"]

_log = logging.getLogger(__name__)

#: ``progress("clips", finished, total)``
Progress = Callable[[str, int, int | None], None]


@dataclass
class BatchResult:
    """What a batch did.

    Attributes:
        root: the batch root.
        statuses: one per clip, in the manifest's order (``batch.csv``'s rows).
        tables: the pooled tables written, by name.
        executor: what ran the tasks ("" when nothing had to run).
        wall_s: the batch's wall-clock time, s.
        report: ``ROOT/report.html`` (None: it could not be written; a warning says why).
    """

    root: Path
    statuses: list[ClipStatus]
    tables: dict[str, Path] = field(default_factory=dict)
    executor: str = ""
    wall_s: float = 0.0
    report: Path | None = None

    @property
    def counts(self) -> dict[str, int]:
        """Clips per status."""
        counts: dict[str, int] = {}
        for s in self.statuses:
            counts[s.status] = counts.get(s.status, 0) + 1
        return counts

    @property
    def failed(self) -> list[ClipStatus]:
        """The clips that failed."""
        return [s for s in self.statuses if s.status == "failed"]


@dataclass
class _Plan:
    """A clip, its tasks and where it stands."""

    entry: ClipEntry
    tasks: list[Task]
    segments: list[Segment] | None
    status: ClipStatus
    #: a segmented clip's pairs as one run with its fused models (``<clip>/whole/``)
    whole: Path | None = None

    @property
    def folders(self) -> list[Path]:
        return [Path(t.out) for t in self.tasks]


def run_batch(
    source: str | Path,
    out: str | Path,
    *,
    camera: str | Path | None = None,
    belt: str | Path | None = None,
    pattern: str = "*.mp4",
    settings: dict[str, Any] | None = None,
    workers: int | None = None,
    threads_per_worker: int | None = None,
    scheduler: Any = None,
    cluster: str | None = None,
    cluster_options: dict[str, Any] | None = None,
    executor: Executor | None = None,
    segment_frames: int | None = None,
    segment_overlap_frames: int = DEFAULT_OVERLAP_FRAMES,
    retry_failed: bool = False,
    report: bool = False,
    max_tries: int = 3,
    progress: Progress | None = None,
    poll_s: float = 0.5,
) -> BatchResult:
    """Run every clip of a manifest or folder into ``out``, resuming what is there.

    Args:
        source: a CSV/YAML manifest or a folder of clips (see
            :mod:`motionstereo.batch.manifest`).
        out: the batch root: ``<clip id>/`` per clip, ``batch.csv``, the pooled tables.
        camera, belt: every clip's camera and belt unless the manifest gives its own (a
            folder needs both).
        pattern: a folder's clips (glob).
        settings: settings for every clip (:func:`motionstereo.reconstruct` keywords such
            as ``baseline_mm``, ``foreground``, ``models``; the manifest's own win).
        workers: local worker processes (default: one per two CPUs).
        threads_per_worker: threads of each clip (default: the CPUs shared out among the
            workers, at most 2; on Dask each host's CPUs among its worker threads).
        scheduler: a Dask scheduler's address (``tcp://HOST:PORT``), a
            :class:`distributed.Client` or a cluster object (``LocalCluster``): run there.
        cluster: ``"slurm"`` or ``"pbs"``: start Dask workers as batch jobs
            (:func:`~motionstereo.batch.executors.jobqueue_cluster`, options from
            ``cluster_options``).
        cluster_options: keyword options of
            :func:`~motionstereo.batch.executors.jobqueue_cluster` (``jobs``, ``cores``,
            ``memory``, ``walltime``, ``queue``, ``account``, ``job_extra``).
        executor: an executor of your own (wins over the above).
        segment_frames: split clips longer than this into segments of this many frames.
        segment_overlap_frames: each segment's lead-in (at least the pair span; see
            :mod:`motionstereo.batch.segments`).
        retry_failed: run clips that failed in an earlier batch again.
        report: write each clip's ``report.html`` (as ``motionstereo run`` does).
        max_tries: attempts per task when worker processes die under it.
        progress: ``progress("clips", finished, total)`` as clips end.
        poll_s: how often the batch looks at its workers, s.

    Returns:
        The :class:`BatchResult` (``batch.csv`` says the same).

    Raises:
        InputError: a bad manifest or option, another batch writing into ``out``, or an
            executor that cannot start (a missing package names its install). A clip that
            fails does not raise: it is ``failed`` in ``batch.csv``, with its reason.
    """
    t0 = time.perf_counter()
    _check_batch_options(workers, scheduler, cluster, max_tries)
    entries = load_clips(source, camera=camera, belt=belt, pattern=pattern, settings=settings)
    if segment_frames is not None:
        _check_segmentable(entries)
        plan_segments(10 * segment_frames, segment_frames, segment_overlap_frames)  # checks
    root = Path(out)
    with output_lock(root, command="batch"):
        previous = read_status(root)
        plans = [_plan(entry, root, previous, segment_frames=segment_frames,
                       overlap=segment_overlap_frames, report=report,
                       retry_failed=retry_failed) for entry in entries]
        statuses = [p.status for p in plans]
        write_status(root, statuses)
        described = _run_tasks(plans, root, executor, lambda: _make_executor(
            workers, threads_per_worker, scheduler, cluster, cluster_options),
            max_tries=max_tries, progress=progress, poll_s=poll_s)
        tables = _pool(root, _finished_clips(plans), plans)
        write_status(root, statuses)
        page = _batch_report(root)
    result = BatchResult(root, statuses, tables, described, time.perf_counter() - t0, page)
    _log.info("batch: %s -> %s", ", ".join(f"{n} {k}" for k, n in result.counts.items()),
              root / STATUS_FILE)
    return result


def _check_batch_options(workers: int | None, scheduler: Any, cluster: str | None,
                         max_tries: int) -> None:
    """Refuse two executors at once (``workers``, ``scheduler``, ``cluster``) and a bad
    ``max_tries``.

    Raises:
        InputError: which options clash, or the bad value.
    """
    given = [name for name, value in (("scheduler", scheduler), ("cluster", cluster))
             if value is not None]
    if len(given) > 1 or (given and workers is not None):
        both = [*(["workers"] if workers is not None else []), *given]
        raise InputError(f"choose one executor: {' and '.join(both)} were both given")
    if isinstance(max_tries, bool) or not isinstance(max_tries, int) or max_tries < 1:
        raise InputError(f"max_tries must be an integer >= 1, got {max_tries!r}")


def _run_tasks(plans: list[_Plan], root: Path, executor: Executor | None,
               make_executor: Callable[[], Executor], *, max_tries: int,
               progress: Progress | None, poll_s: float) -> str:
    """Run the queued clips' tasks that are not done yet.

    Args:
        plans: every clip's plan (their statuses are updated).
        root: the batch root (``batch.csv`` kept up to date).
        executor: the caller's executor (left open), or None.
        make_executor: without ``executor``, makes the one used (closed at the end); not
            called when there is nothing to run.
        max_tries, progress, poll_s: as in :func:`run_batch`.

    Returns:
        What ran the tasks (``Executor.describe``; "" when nothing had to run).
    """
    todo = [t for p in plans if p.status.status == "queued" for t in p.tasks
            if t.key not in p.status.results]
    if not todo:
        return ""
    runner = executor or make_executor()
    described = runner.describe()
    _log.info("batch: %d clip(s), %d task(s) to run on %s", len(
        [p for p in plans if p.status.status == "queued"]), len(todo), described)
    threads = runner.threads
    todo = [dataclasses.replace(t, threads=threads) for t in todo]
    try:
        _drive(runner, todo, plans, root, max_tries=max_tries, progress=progress,
               poll_s=poll_s)
    finally:
        if executor is None:
            runner.close()
    return described


def _finished_clips(plans: list[_Plan]) -> list[FinishedClip]:
    """The done clips' run folders to pool: a segmented clip's ``whole/`` when its models
    were fused there, else its task folders."""
    finished = []
    for plan in plans:
        if plan.status.status != "done":
            continue
        if plan.whole is not None:  # one run folder of the whole clip, models fused
            finished.append(FinishedClip(plan.entry, [plan.whole]))
        else:
            finished.append(FinishedClip(plan.entry, plan.folders, plan.segments))
    return finished


def _batch_report(root: Path) -> Path | None:
    """``ROOT/report.html`` at the end of the batch; a failure is one warning line (the
    batch's own files are written)."""
    try:
        return write_batch_report(root)
    except ReportUnavailableError:
        _log.warning("batch report skipped: matplotlib is not installed (%s)", INSTALL_HINT)
    except (InputError, OSError, ValueError) as exc:
        _log.warning("batch report not written: %s", str(exc).splitlines()[0] if str(exc)
                     else type(exc).__name__)
    return None


def _check_segmentable(entries: list[ClipEntry]) -> None:
    """Segments make the pairs of the whole clip only pair by pair."""
    for e in entries:
        if e.settings.get("pair_stride", 1) != 1 or e.settings.get("max_pairs") is not None:
            raise InputError(f"{e.where}: a clip with pair_stride or max_pairs cannot be split "
                             "into segments (which pairs it keeps depends on the pairs before): "
                             "leave out --segment-frames, or those settings")


def _plan(entry: ClipEntry, root: Path, previous: dict[str, dict[str, str]], *,
          segment_frames: int | None, overlap: int, report: bool,
          retry_failed: bool) -> _Plan:
    """A clip's tasks, and whether it is finished, failed before, or to run."""
    folder = root / entry.clip_id
    settings = dict(entry.settings)
    status = ClipStatus(entry.clip_id, str(entry.clip))
    earlier = previous.get(entry.clip_id, {})
    segments = None
    try:
        if segment_frames is not None:
            frames = count_frames(entry.clip, _timing(settings).as_kwargs())
            if frames is not None and frames > segment_frames:
                segments = plan_segments(frames, segment_frames, overlap)
                if len(segments) == 1:
                    segments = None
    except InputError as exc:  # the clip cannot be read: it fails with that reason
        status.status, status.reason = "failed", str(exc)
        return _Plan(entry, [], None, status)
    if segments is None:
        tasks = [Task(entry.clip_id, entry.clip_id, str(entry.clip.resolve()),
                      str(entry.camera.resolve()), str(entry.belt.resolve()),
                      str(folder.resolve()), settings, report=report)]
    else:
        settings["models"] = False  # a segment's tracks end at its seams (see segments.py)
        _write_plan(folder, segments, segment_frames or 0, overlap)
        tasks = [Task(f"{entry.clip_id}/{seg.name}", entry.clip_id, str(entry.clip.resolve()),
                      str(entry.camera.resolve()), str(entry.belt.resolve()),
                      str((folder / "segments" / seg.name).resolve()),
                      {**settings, **seg.settings()}, report=report, segment=seg.index)
                 for seg in segments]
        status.segments = len(segments)
        status.note = ("segmented: models fused over the whole clip (whole/)"
                       if entry.settings.get("models", True) else "segmented")
    plan = _Plan(entry, tasks, segments, status)
    done = {t.key: s for t in tasks if (s := finished_run(t)) is not None}
    for key, summary in done.items():
        status.results[key] = {"status": "done", "pairs": int(summary.get("pairs", 0)),
                               "objects": int(summary.get("objects_found", 0)),
                               "duration_s": float(summary.get("timings_s", {}).get("total",
                                                                                    0.0)),
                               "peak_rss_mb": None, "earlier": True}
    if len(done) == len(tasks):
        _finish(plan)
        if status.status == "done":
            status.note = "; ".join(x for x in ("finished by an earlier batch", status.note)
                                    if x)
            for name, kind in (("duration_s", float), ("peak_rss_mb", float)):
                if earlier.get(name):
                    setattr(status, name, kind(earlier[name]))
            status.worker = earlier.get("worker", "")
        return plan
    if earlier.get("status") == "failed" and not retry_failed:
        status.status = "failed"
        status.reason = earlier.get("reason", "") or "failed in an earlier batch"
        status.note = "failed in an earlier batch; --retry-failed runs it again"
    return plan


def _write_plan(folder: Path, segments: list[Segment], segment_frames: int,
                overlap: int) -> None:
    """``<clip>/segments.json``; segment folders of another plan are removed."""
    folder.mkdir(parents=True, exist_ok=True)
    names = {s.name for s in segments}
    for old in sorted((folder / "segments").glob("*")) if (folder / "segments").is_dir() else []:
        if old.is_dir() and old.name not in names:
            shutil.rmtree(old)
    write_json_atomic(folder / PLAN_FILE, {
        "segment_frames": segment_frames, "overlap_frames": overlap,
        "segments": [dataclasses.asdict(s) for s in segments]}, indent=1)


def _timing(settings: dict[str, Any]) -> Any:
    """The :class:`~motionstereo.video.source.FolderTiming` a clip's settings ask for (as
    :func:`motionstereo.reconstruct` makes it)."""
    fps = settings.get("fps")
    csv_path = settings.get("timestamps_csv")
    return FolderTiming(fps=None if fps is None else float(fps),
                        timestamps_from_names=settings.get("timestamps_from_names"),
                        timestamps_csv=None if csv_path is None else str(csv_path))


def finished_run(task: Task) -> dict[str, Any] | None:
    """The summary of the task's run folder when it holds this very run, finished: its
    ``summary.json`` says complete, its ``run_settings.json`` and configuration are what this
    task's inputs and settings give, and its models are done when asked for. None otherwise
    (or when anything cannot be read: the run then says why)."""
    # the pipeline (numba) costs ~3 s to import: `import motionstereo.batch` (and so
    # `motionstereo batch --help`, load_clips) does without it
    from motionstereo.pipeline.monocular import PipelineConfig, config_to_dict
    from motionstereo.pipeline.run import load_inputs, make_segmenter_for, run_settings

    out = Path(task.out)
    try:
        summary = json.loads((out / "summary.json").read_text())
        recorded = json.loads((out / "run_settings.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or summary.get("complete") is not True:
        return None
    settings = dict(task.settings)
    models = bool(settings.pop("models", True))
    try:
        fields = {f.name for f in dataclasses.fields(PipelineConfig)}
        config = PipelineConfig(**{k: v for k, v in settings.items() if k in fields})
        geometry = load_inputs(task.camera, task.belt,
                               allow_other_camera=bool(settings.get("allow_other_camera")))
        name = settings.get("segmentation", "auto")
        name = "none" if name is None else name
        segmenter = make_segmenter_for("threshold" if name == "auto" else name, geometry,
                                       masks_dir=settings.get("masks"),
                                       onnx_model=settings.get("onnx_model"))
        expected = run_settings(task.clip, geometry, config, segmenter, _timing(settings))
    except (InputError, OSError, ValueError):
        return None
    if recorded != expected:
        return None
    if summary.get("config") != json.loads(json.dumps(config_to_dict(config))):
        return None  # run_settings.json is written before the run's summary is removed
    if models and summary.get("pairs") and summary.get("models") != "done":
        return None
    return summary


def _make_executor(workers: int | None, threads: int | None, scheduler: Any,
                   cluster: str | None, cluster_options: dict[str, Any] | None) -> Executor:
    if cluster is not None:
        options = dict(cluster_options or {})
        if threads is not None:
            options.setdefault("threads_per_worker", threads)
        made = jobqueue_cluster(cluster, **options)
        client = import_distributed().Client(made)
        return DaskExecutor(client, threads=threads, owned=(client, made))
    if scheduler is not None:
        if isinstance(scheduler, str):
            return DaskExecutor(scheduler, threads=threads)
        if hasattr(scheduler, "submit"):  # a Client
            return DaskExecutor(scheduler, threads=threads)
        if hasattr(scheduler, "scheduler_address"):  # a cluster object
            client = import_distributed().Client(scheduler)
            return DaskExecutor(client, threads=threads, owned=(client,))
        raise InputError(f"scheduler must be an address, a Client or a cluster, got "
                         f"{type(scheduler).__name__}")
    return LocalExecutor(workers or default_workers(available_cpus()), threads=threads)


def _drive(runner: Executor, todo: list[Task], plans: list[_Plan], root: Path, *,
           max_tries: int, progress: Progress | None, poll_s: float) -> None:
    """Run the tasks, keeping ``batch.csv`` up to date."""
    drive = _Drive(runner, todo, plans, max_tries=max_tries, progress=progress)
    statuses = [p.status for p in plans]
    try:
        while drive.pending or drive.running:
            drive.submit_ready()
            changed = False
            for event in runner.poll(poll_s):
                changed = drive.handle(event) or changed
            if changed:
                write_status(root, statuses)
    except BaseException:
        drive.abandon_running()
        write_status(root, statuses)
        raise


class _Drive:
    """The state of :func:`_drive`: the tasks waiting, running and tried, and the clips
    ended."""

    def __init__(self, runner: Executor, todo: list[Task], plans: list[_Plan], *,
                 max_tries: int, progress: Progress | None) -> None:
        self.runner = runner
        self.max_tries = max_tries
        self.progress = progress
        self.by_key = {t.key: t for t in todo}
        self.plan_of = {t.key: p for p in plans for t in p.tasks}
        self.pending: deque[Task] = deque(todo)
        self.running: dict[str, Task] = {}
        self.tries: dict[str, int] = {}
        self.total = len(plans)
        self.ended = sum(1 for p in plans if p.status.status in ("done", "failed"))

    def submit_ready(self) -> None:
        """Submit waiting tasks while the executor has free slots."""
        while self.pending and len(self.running) < self.runner.slots():
            task = self.pending.popleft()
            self.runner.submit(task)
            self.running[task.key] = task
            self.tries[task.key] = self.tries.get(task.key, 0) + 1
            status = self.plan_of[task.key].status
            status.tries = max(status.tries, self.tries[task.key])

    def handle(self, event: PoolEvent) -> bool:
        """Take one event of the executor; whether a clip's status may have changed."""
        plan = self.plan_of.get(event.key)
        if plan is None or event.key not in self.running:
            return False
        status = plan.status
        if event.kind == "started":
            if status.status == "queued":
                status.status = "running"
            status.worker = event.worker or status.worker
            return True
        self.running.pop(event.key)
        if event.kind == "died":
            if self.tries[event.key] < self.max_tries:
                _log.info("batch: %s: %s; trying it again", event.key, event.reason)
                self.pending.appendleft(self.by_key[event.key])
                return True
            result = {"status": "failed", "reason": f"{event.reason} ({self.tries[event.key]}"
                      " tries)", "duration_s": None, "peak_rss_mb": None}
        else:
            result = event.result or {}
        status.results[event.key] = result
        if status.status in ("done", "failed"):
            return True  # an earlier segment failed it already
        if self._task_done(plan, event.key, result):
            self.ended += 1
            if self.progress is not None:
                self.progress("clips", self.ended, self.total)
        return True

    def _task_done(self, plan: _Plan, key: str, result: dict[str, Any]) -> bool:
        """A task of a clip still open ended with ``result``; whether the clip ended (a task
        that failed fails it; the last task done finishes it)."""
        status = plan.status
        if result.get("status") != "done":
            task = self.by_key[key]
            where = "" if task.segment is None else \
                f"{plan.segments[task.segment].describe()}: "  # type: ignore[index]
            status.status = "failed"
            status.reason = where + (result.get("reason") or "failed")
            _aggregate(plan)
            _log.warning("batch: %s failed: %s", plan.entry.clip_id, status.reason)
            return True
        if not all(t.key in status.results for t in plan.tasks):
            return False
        _finish(plan)
        if status.status == "failed":
            _log.warning("batch: %s failed: %s", plan.entry.clip_id, status.reason)
        else:
            _log.info("batch: %s done: %s pair(s) in %.1f s", plan.entry.clip_id,
                      status.pairs, status.duration_s or 0.0)
        return True

    def abandon_running(self) -> None:
        """The batch stops: the running clips go back to ``queued`` (the next batch resumes
        them)."""
        for key in self.running:
            status = self.plan_of[key].status
            if status.status == "running":
                status.status = "queued"
                status.note = "interrupted; the next batch resumes it"


def _aggregate(plan: _Plan) -> None:
    """The clip's numbers from its tasks' results."""
    status = plan.status
    results = list(status.results.values())
    done = [r for r in results if r.get("status") == "done"]
    status.pairs = sum(int(r.get("pairs") or 0) for r in done)
    status.objects = sum(int(r.get("objects") or 0) for r in done)
    durations = [float(r["duration_s"]) for r in results if r.get("duration_s") is not None]
    status.duration_s = sum(durations) if durations else None
    peaks = [float(r["peak_rss_mb"]) for r in results if r.get("peak_rss_mb") is not None]
    status.peak_rss_mb = max(peaks) if peaks else None


def _finish(plan: _Plan) -> None:
    """A clip whose tasks are all done: its seams checked (segments), its numbers."""
    status = plan.status
    _aggregate(plan)
    try:
        if plan.segments is not None:
            check_seams(plan.folders, plan.segments)
            pairs = retrack(plan.folders, plan.segments)
            if plan.entry.settings.get("models", True):
                plan.whole = _fuse_models(plan, pairs)
                status.tracks = _rows(plan.whole / "tracks.csv")
            else:
                status.tracks = len(track_rows(pairs))
        else:
            result = status.results.get(plan.tasks[0].key, {})
            status.tracks = result.get("tracks") if not result.get("earlier") else \
                _rows(plan.folders[0] / "tracks.csv")
    except (InputError, OSError, ValueError, KeyError) as exc:
        status.status, status.reason = "failed", str(exc).splitlines()[0]
        return
    status.status, status.reason = "done", ""


def _fuse_models(plan: _Plan, pairs: list[Any]) -> Path:
    """A segmented clip's models: its segments joined into ``<clip>/whole/`` (one run of the
    whole clip) and the models stage run there, in the batch process, after its last
    segment (a rerun with the same segments skips both)."""
    from motionstereo.reconstruct.model_files import build_object_models  # numba: see above

    assert plan.segments is not None
    whole = merge_segments(plan.folders[0].parent.parent, plan.folders, plan.segments, pairs)
    build_object_models(whole, progress=lambda *_: None)
    if any(t.report for t in plan.tasks):
        report_after_run(whole)
    return whole


def _rows(path: Path) -> int:
    try:
        with open(path) as fh:
            return max(0, sum(1 for _ in fh) - 1)
    except OSError:
        return 0


def _pool(root: Path, finished: list[FinishedClip], plans: list[_Plan]) -> dict[str, Path]:
    """The pooled tables; a clip whose files cannot be pooled fails, with the reason."""
    try:
        return write_pooled(root, finished)
    except (InputError, OSError, ValueError, KeyError):
        pass
    good = []
    for clip in finished:  # find the clip(s) at fault
        try:
            write_pooled(root, [clip])
            good.append(clip)
        except (InputError, OSError, ValueError, KeyError) as exc:
            status = next(p.status for p in plans if p.entry.clip_id == clip.entry.clip_id)
            status.status = "failed"
            status.reason = f"its tables cannot be pooled: {str(exc).splitlines()[0]}"
    return write_pooled(root, good)
