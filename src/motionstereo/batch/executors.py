"""Where a batch's tasks run: local worker processes, or a Dask cluster.

Every executor runs :func:`~motionstereo.batch.tasks.run_task` on a
:class:`~motionstereo.batch.tasks.Task` and reports what happened as
:class:`~motionstereo.batch.pool.PoolEvent` objects (``started``, ``finished``, ``died``),
so the batch keeps its status table the same way whatever runs it:

- :class:`LocalExecutor`: ``workers`` processes on this machine
  (:class:`~motionstereo.batch.pool.ProcessPool`); a killed worker's task comes back as
  ``died`` and the batch queues it again.
- :class:`DaskExecutor`: a ``distributed`` cluster: an existing scheduler
  (``--scheduler tcp://HOST:PORT``), a :class:`distributed.LocalCluster`, or a SLURM/PBS
  cluster made by dask-jobqueue (:func:`jobqueue_cluster`). Dask itself reschedules the task
  of a worker that died (``distributed.scheduler.allowed-failures`` times, then the task
  fails with ``KilledWorker``).

A worker should run one task at a time (Dask: ``--nthreads 1`` per worker process, as
:func:`jobqueue_cluster` sets up): the task's threads are its share of the machine's CPUs,
and its peak memory is its process's.
"""

from __future__ import annotations

import contextlib
import socket
import uuid
from collections.abc import Callable
from typing import Any, Protocol
from urllib.parse import urlsplit

from motionstereo.batch.pool import PoolEvent, ProcessPool
from motionstereo.batch.tasks import Task, run_task
from motionstereo.errors import InputError
from motionstereo.pipeline._workers import DEFAULT_MAX_WORKERS, available_cpus

#: what to install for the Dask executors
DASK_HINT = "pip install 'motionstereo[batch]' (dask[distributed])"
JOBQUEUE_HINT = "pip install dask-jobqueue"
CLUSTER_KINDS = ("slurm", "pbs")


class Executor(Protocol):
    """Runs tasks and says what happened."""

    #: the threads each task may use
    threads: int

    def slots(self) -> int:
        """How many tasks may run at once now."""

    def submit(self, task: Task) -> None:
        """Start (or queue) a task."""

    def poll(self, timeout_s: float) -> list[PoolEvent]:
        """Wait up to ``timeout_s`` for events."""

    def describe(self) -> str:
        """One line: what runs the tasks."""

    def close(self) -> None:
        """Release the workers."""


class LocalExecutor:
    """``workers`` processes on this machine, ``threads`` threads each.

    Args:
        workers: worker processes.
        threads: threads per worker (None: the CPUs this process may use, shared out).
    """

    def __init__(self, workers: int, *, threads: int | None = None) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise InputError(f"workers must be an integer >= 1, got {workers!r}")
        cpus = available_cpus()
        self.threads = default_threads(cpus, workers) if threads is None else int(threads)
        if self.threads < 1:
            raise InputError(f"threads per worker must be >= 1, got {threads!r}")
        self.workers = workers
        self.pool = ProcessPool(workers, threads=self.threads)

    def slots(self) -> int:
        return self.workers

    def submit(self, task: Task) -> None:
        self.pool.submit(task)

    def poll(self, timeout_s: float) -> list[PoolEvent]:
        return self.pool.poll(timeout_s)

    def describe(self) -> str:
        return f"{self.workers} local worker process(es), {self.threads} thread(s) each"

    def close(self) -> None:
        self.pool.close()


def default_threads(cpus: int, workers: int) -> int:
    """Threads per worker that share ``cpus`` among ``workers`` without oversubscribing, at
    most the two matching threads a single ``run`` uses by default."""
    return max(1, min(DEFAULT_MAX_WORKERS, cpus // max(1, workers)))


def default_workers(cpus: int) -> int:
    """Worker processes for a machine of ``cpus`` CPUs: one per two CPUs (each with the two
    matching threads of a single ``run``)."""
    return max(1, cpus // DEFAULT_MAX_WORKERS)


class DaskExecutor:
    """Tasks on a Dask ``distributed`` cluster.

    Args:
        client: a :class:`distributed.Client` (or the address of a scheduler).
        threads: threads per task (None: each host's CPUs shared out among its worker
            threads, the smallest share over the hosts).
        owned: objects to close with the executor (a cluster it made).
        wait_for_workers_s: how long to wait for a first worker (a job queue may take long).
    """

    def __init__(self, client: Any, *, threads: int | None = None,
                 owned: tuple[Any, ...] = (), wait_for_workers_s: float = 600.0) -> None:
        distributed = import_distributed()
        self._owned = list(owned)
        if isinstance(client, str):
            _reachable(client)
            try:
                client = distributed.Client(client, timeout=30)
            except (OSError, TimeoutError) as exc:
                raise InputError(f"no Dask scheduler reachable there ({exc})", client) from exc
            self._owned.insert(0, client)
        self.client = client
        self._distributed = distributed
        try:
            client.wait_for_workers(1, timeout=wait_for_workers_s)
        except (TimeoutError, OSError) as exc:
            self.close()
            raise InputError(f"the Dask cluster has no worker after {wait_for_workers_s:g} s "
                             f"({exc})", str(client.scheduler.address)) from exc
        self.threads = self._threads_per_task() if threads is None else int(threads)
        if self.threads < 1:
            raise InputError(f"threads per worker must be >= 1, got {threads!r}")
        self._futures: dict[str, tuple[str, Any]] = {}  # dask key -> (task key, future)
        self._started: set[str] = set()

    def _threads_per_task(self) -> int:
        nthreads = self.client.nthreads()
        cpus = self.client.run(available_cpus)
        info = self.client.scheduler_info(n_workers=-1)["workers"]
        per_host: dict[str, list[int]] = {}
        for address, n in nthreads.items():
            host = info.get(address, {}).get("host", address)
            per_host.setdefault(host, [0, 0])
            per_host[host][0] += int(n)
            per_host[host][1] = max(per_host[host][1], int(cpus.get(address, 1)))
        shares = [max(1, c // max(1, n)) for n, c in per_host.values()]
        return max(1, min(shares)) if shares else 1

    def slots(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def submit(self, task: Task) -> None:
        key = f"motionstereo-batch-{task.key}-{uuid.uuid4().hex[:8]}"
        future = self.client.submit(run_task, task, key=key, pure=False)
        self._futures[key] = (task.key, future)

    def poll(self, timeout_s: float) -> list[PoolEvent]:
        events: list[PoolEvent] = []
        if not self._futures:
            return events
        with contextlib.suppress(self._distributed.TimeoutError, TimeoutError):
            self._distributed.wait([f for _, f in self._futures.values()], timeout=timeout_s,
                                   return_when="FIRST_COMPLETED")
        with contextlib.suppress(OSError, TimeoutError):
            for worker, keys in self.client.processing().items():
                for key in keys:
                    if key in self._futures and key not in self._started:
                        self._started.add(key)
                        events.append(PoolEvent("started", self._futures[key][0],
                                                worker=str(worker)))
        for key, (task_key, future) in list(self._futures.items()):
            if not future.done():
                continue
            del self._futures[key]
            if key not in self._started:
                events.append(PoolEvent("started", task_key))
            self._started.discard(key)
            try:
                result = future.result()
            except Exception as exc:  # infrastructure: KilledWorker, lost data
                result = {"key": task_key, "status": "failed",
                          "reason": _dask_reason(exc), "pairs": 0, "objects": 0, "tracks": 0,
                          "duration_s": 0.0, "peak_rss_mb": None}
            events.append(PoolEvent("finished", task_key, result=result))
        return events

    def describe(self) -> str:
        n = len(self.client.nthreads())
        return (f"Dask cluster at {self.client.scheduler.address}: {n} worker(s), "
                f"{self.threads} thread(s) per task")

    def close(self) -> None:
        for future_key, (_, future) in list(self._futures.items()):
            with contextlib.suppress(Exception):
                future.cancel()
            del self._futures[future_key]
        for thing in self._owned:
            with contextlib.suppress(Exception):
                thing.close()
        self._owned = []


def _reachable(address: str, timeout_s: float = 10.0) -> None:
    """Fail at once, in one line, when nothing listens at a ``tcp://HOST:PORT`` address."""
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme != "tcp" or parts.hostname is None or parts.port is None:
        return  # another protocol (tls://, inproc://): the client says what is wrong
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=timeout_s).close()
    except OSError as exc:
        raise InputError(f"no Dask scheduler reachable there ({exc.strerror or exc})",
                         address) from exc


def _dask_reason(exc: BaseException) -> str:
    name = type(exc).__name__
    if name == "KilledWorker":
        return ("the Dask workers running it died repeatedly (killed, or out of memory?); "
                "see the workers' logs")
    text = str(exc).strip().splitlines()
    return f"{name}: {text[0]}" if text else name


def import_distributed() -> Any:
    """``distributed``, or an InputError that says what to install."""
    try:
        import distributed
    except ImportError as exc:
        raise InputError(f"the Dask executors need dask's 'distributed' package, which is not "
                         f"installed: {DASK_HINT}") from exc
    return distributed


def jobqueue_cluster(kind: str, *, jobs: int = 1, cores: int = 8, memory: str = "16GB",
                     threads_per_worker: int = 2, walltime: str = "04:00:00",
                     queue: str | None = None, account: str | None = None,
                     job_extra: tuple[str, ...] = (), factory: Callable[..., Any] | None = None
                     ) -> Any:
    """A SLURM or PBS cluster of Dask workers (dask-jobqueue), scaled to ``jobs`` jobs.

    Each job books ``cores`` cores and runs ``cores // threads_per_worker`` Dask worker
    processes of one thread each (one clip at a time per process), so every clip gets
    ``threads_per_worker`` of the job's cores (:class:`DaskExecutor` shares each host's CPUs
    out among its worker threads).

    Args:
        kind: ``"slurm"`` or ``"pbs"``.
        jobs: batch jobs to submit.
        cores, memory: one job's cores and memory (``"16GB"``).
        threads_per_worker: cores per clip.
        walltime: a job's time limit (``HH:MM:SS``).
        queue, account: the scheduler's queue/partition and account, if needed.
        job_extra: extra lines for the job script's directives (``--gres=gpu:1``...).
        factory: the cluster class (for tests; default dask-jobqueue's).

    Returns:
        The cluster (``cluster.job_script()`` shows what is submitted).

    Raises:
        InputError: an unknown kind, bad numbers, or dask-jobqueue not installed.
    """
    if kind not in CLUSTER_KINDS:
        raise InputError(f"--cluster must be one of {', '.join(CLUSTER_KINDS)}, got {kind!r}")
    for name, value in (("jobs", jobs), ("cores", cores),
                        ("threads_per_worker", threads_per_worker)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InputError(f"{name} must be an integer >= 1, got {value!r}")
    if factory is None:
        import_distributed()
        try:
            import dask_jobqueue
        except ImportError as exc:
            raise InputError(f"--cluster {kind} needs dask-jobqueue, which is not installed: "
                             f"{JOBQUEUE_HINT} (see docs/batch.md for the recipe)") from exc
        factory = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}[kind]
    processes = max(1, cores // threads_per_worker)
    # one thread per worker process (dask-jobqueue's threads are cores / processes), the job
    # booking all its cores: each clip's own threads use the rest
    options: dict[str, Any] = {"cores": processes, "processes": processes, "memory": memory,
                               "walltime": walltime,
                               "job_extra_directives": list(job_extra)}
    if kind == "slurm":
        options["job_cpu"] = cores
    else:
        options["resource_spec"] = f"select=1:ncpus={cores}:mem={memory}"
    if queue:
        options["queue"] = queue
    if account:
        options["account"] = account
    try:
        cluster = factory(**options)
    except (ValueError, TypeError, OSError) as exc:
        raise InputError(f"--cluster {kind}: {exc}") from exc
    cluster.scale(jobs=jobs)
    return cluster
