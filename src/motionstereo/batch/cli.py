"""``motionstereo batch MANIFEST_OR_FOLDER --out ROOT``: many clips, locally or on Dask."""

from __future__ import annotations

import argparse
from pathlib import Path

from motionstereo.batch import run_batch
from motionstereo.batch.manifest import parse_setting
from motionstereo.batch.segments import DEFAULT_OVERLAP_FRAMES
from motionstereo.cli_types import int_at_least
from motionstereo.errors import InputError
from motionstereo.log import ProgressReporter


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``batch``."""
    parser.add_argument("source", type=Path, metavar="MANIFEST_OR_FOLDER",
                        help="a CSV or YAML manifest (clip, camera, belt, optional id, "
                        "start_time, settings and metadata columns) or a folder of clips")
    parser.add_argument("--out", required=True, type=Path, help="the batch root: a folder per "
                        "clip, batch.csv, pooled tracks.csv and objects.csv")
    parser.add_argument("--camera", help="camera file of every clip the manifest gives none "
                        "(a folder: of every clip)")
    parser.add_argument("--belt", help="belt file of every clip the manifest gives none")
    parser.add_argument("--pattern", default="*.mp4", help="a folder's clips (glob, default "
                        "'*.mp4'; '**/*.mp4' descends)")
    parser.add_argument("--set", dest="settings", action="append", default=[],
                        metavar="KEY=VALUE", help="a setting of every clip, as `run` has it "
                        "(baseline_mm=62, foreground=geometry, clouds=objects...); repeatable; "
                        "a manifest's own win")
    parser.add_argument("--no-models", action="store_true", help="do not fuse per-object "
                        "models (tracks.csv then comes from `motionstereo models` later)")
    parser.add_argument("--report", action="store_true", help="write each clip's report.html "
                        "(ROOT/report.html, the batch's, is written every time)")
    parser.add_argument("--retry-failed", action="store_true",
                        help="run the clips that failed in an earlier batch again")
    where = parser.add_argument_group("where the clips run (default: local worker processes)")
    where.add_argument("--workers", type=int_at_least(1), help="local worker processes "
                       "(default: one per two CPUs)")
    where.add_argument("--threads-per-worker", type=int_at_least(1), help="threads of each "
                       "clip (default: the CPUs shared out among the workers, at most 2)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                       help="an existing Dask distributed scheduler")
    where.add_argument("--cluster", choices=["slurm", "pbs"], help="start Dask workers as "
                       "SLURM or PBS jobs (needs dask-jobqueue; see docs/batch.md)")
    where.add_argument("--jobs", type=int_at_least(1), default=1, help="--cluster: batch jobs")
    where.add_argument("--job-cores", type=int_at_least(1), default=8,
                       help="--cluster: cores per job (default 8)")
    where.add_argument("--job-memory", default="16GB", help="--cluster: memory per job")
    where.add_argument("--walltime", default="04:00:00", help="--cluster: a job's time limit")
    where.add_argument("--queue", help="--cluster: queue or partition")
    where.add_argument("--account", help="--cluster: account to charge")
    where.add_argument("--job-extra", action="append", default=[], metavar="DIRECTIVE",
                       help="--cluster: an extra job-script directive (repeatable)")
    long = parser.add_argument_group("long clips")
    long.add_argument("--segment-frames", type=int_at_least(2), help="split clips longer than "
                      "this into segments of this many frames, run on several workers")
    long.add_argument("--segment-overlap-frames", type=int_at_least(1), default=None,
                      help="frames each segment reads before its own (default 64: the pair "
                      "buffer's reach)")


def run(args: argparse.Namespace) -> int:
    """Run the batch; exit code 1 when a clip failed."""
    settings = dict(parse_setting(text) for text in args.settings)
    if args.no_models:
        settings["models"] = False
    if args.segment_overlap_frames is not None and args.segment_frames is None:
        raise InputError("--segment-overlap-frames needs --segment-frames")
    cluster_options = None
    if args.cluster:
        cluster_options = {"jobs": args.jobs, "cores": args.job_cores, "memory": args.job_memory,
                           "walltime": args.walltime, "queue": args.queue,
                           "account": args.account, "job_extra": tuple(args.job_extra)}
    with ProgressReporter("batch") as progress:
        result = run_batch(
            args.source, args.out, camera=args.camera, belt=args.belt, pattern=args.pattern,
            settings=settings, workers=args.workers,
            threads_per_worker=args.threads_per_worker, scheduler=args.scheduler,
            cluster=args.cluster, cluster_options=cluster_options,
            segment_frames=args.segment_frames,
            segment_overlap_frames=args.segment_overlap_frames or DEFAULT_OVERLAP_FRAMES,
            retry_failed=args.retry_failed, report=args.report, progress=progress)
    counts = ", ".join(f"{n} {status}" for status, n in result.counts.items())
    print(f"{len(result.statuses)} clip(s): {counts} in {result.wall_s:.0f} s"
          + (f" on {result.executor}" if result.executor else "") + f" -> {args.out}")
    for status in result.failed:
        print(f"  failed: {status.clip_id}: {status.reason}")
    for name in ("tracks.csv", "objects.csv", "objects.parquet"):
        if name in result.tables:
            print(f"pooled: {result.tables[name]}")
    print(f"status: {Path(args.out) / 'batch.csv'}")
    if result.report is not None:
        print(f"report: {result.report}")
    return 1 if result.failed else 0
