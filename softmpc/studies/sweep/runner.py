"""Running a study's points: serially, on a local Dask cluster, or on a Dask scheduler.

Points run in chunks (:func:`chunk_size` points each), each chunk one ``dask.distributed``
task (:func:`~softmpc.studies.sweep.point.run_points`, which runs the chunk's closed loops
together through :func:`softmpc.sim.batched_loop.simulate_batch`; serially the same chunks
run in this process), on a ``LocalCluster`` started for the sweep (workers bound to
127.0.0.1, no dashboard) or on an existing scheduler. :func:`run_study` appends each row
to the journal as its chunk finishes, so an interrupted study loses at most its running
chunks and ``resume=True`` runs only the missing points; the rows of a point do not
depend on where it ran, so the table is the same serially or on any number of workers.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

from softmpc._atomic import check_output
from softmpc._validation import check_allocation, format_size
from softmpc.errors import InvalidParameterError, SoftMPCError
from softmpc.studies.sweep.dependencies import require
from softmpc.studies.sweep.journal import JOURNAL_NAME, check_journal, open_journal
from softmpc.studies.sweep.point import STATUS_FAILED, run_point, run_points
from softmpc.studies.sweep.report import write_outputs
from softmpc.studies.sweep.study import Study, StudyPoint

__all__ = [
    "CHUNKS_PER_WORKER",
    "CONNECT_TIMEOUT",
    "MAX_CHUNK",
    "MAX_WORKERS_PER_CORE",
    "WORKER_BYTES",
    "SweepOutcome",
    "check_scheduler_address",
    "check_workers",
    "chunk_size",
    "iter_rows",
    "local_cluster",
    "run_study",
]

_PURPOSE = "a sweep on a Dask cluster"

_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")
"""The schemes of Dask's communication layers (``distributed.comm``)."""

CONNECT_TIMEOUT = 10.0
"""How long to wait for a scheduler named by ``scheduler=`` to answer [s]."""

MAX_WORKERS_PER_CORE = 2
"""The most local worker processes per CPU core a sweep starts."""

WORKER_BYTES = 256 * 2**20
"""The memory one local worker process takes [bytes], with a margin (docs/sweeps.md)."""


CHUNKS_PER_WORKER = 2
"""The chunks per worker (serially: in all) a sweep's points are split into, so that the
workers finish together although chunks take unequal times."""

MAX_CHUNK = 16
"""The most points a chunk holds: its rows reach the journal together, so this bounds what
an interruption loses, and the memory a task's recordings take."""


def chunk_size(points: int, workers: int) -> int:
    """Points per chunk for ``points`` points on ``workers`` workers (serially: 1):
    ceil(points / (workers x :data:`CHUNKS_PER_WORKER`)), at least 1, at most
    :data:`MAX_CHUNK`."""
    share = math.ceil(points / (max(workers, 1) * CHUNKS_PER_WORKER))
    return max(1, min(MAX_CHUNK, share))


def local_cluster(n_workers: int) -> Any:
    """A LocalCluster of single-threaded worker processes listening on 127.0.0.1 only.

    Every server of the cluster binds to 127.0.0.1: the scheduler, the workers and the
    scheduler's HTTP endpoint, which Dask starts even without a dashboard; it gets a free
    port (``127.0.0.1:0``) because Dask's default 8787 warns and moves when taken.

    Args:
        n_workers: worker processes (one thread each).

    Returns:
        The cluster (a context manager: leaving it shuts every process down).

    Raises:
        MissingDependencyError: dask.distributed is not installed.
    """
    distributed = require("distributed", _PURPOSE)
    return distributed.LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": False},
    )


def check_scheduler_address(address: object) -> str:
    """``address`` as a Dask scheduler address, ``[SCHEME://]HOST:PORT``.

    Raises:
        InvalidParameterError: not a string of that form (a known scheme, a host, a port in
            1-65535).
    """
    text = address if isinstance(address, str) else ""
    scheme, sep, location = text.rpartition("://")
    host, colon, port = location.rpartition(":")
    host = host.removeprefix("[").removesuffix("]")  # an IPv6 address in brackets
    problem = ""
    if sep and scheme not in _SCHEMES:
        problem = f"unknown scheme {scheme!r} (known: {', '.join(_SCHEMES)})"
    elif not colon or not host or any(c.isspace() for c in host):
        problem = "a host and a port are needed"
    elif not port.isdigit() or not 1 <= int(port) <= 65535:
        problem = f"the port must be an integer in 1-65535, got {port!r}"
    if problem:
        raise InvalidParameterError(
            f"scheduler must be an address like tcp://HOST:PORT, got {address!r}: {problem}"
        )
    return text


def check_workers(workers: int, points: int) -> int:
    """The number of local worker processes to start for ``points`` points.

    At most one per point; refused beyond :data:`MAX_WORKERS_PER_CORE` per core or beyond
    the memory :data:`WORKER_BYTES` each would take.

    Raises:
        InvalidParameterError: ``workers`` < 0, too many for the cores or the memory (the
            message gives the estimate).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise InvalidParameterError(f"workers must be an integer >= 0, got {workers!r}")
    cores = _cores()
    if workers > MAX_WORKERS_PER_CORE * cores:
        raise InvalidParameterError(
            f"workers = {workers} would start {workers} worker processes on {cores} cores "
            f"(about {format_size(workers * WORKER_BYTES)} of memory): a sweep's points are "
            f"CPU-bound, so more than {MAX_WORKERS_PER_CORE} per core only cost memory and "
            f"start-up time; give at most {MAX_WORKERS_PER_CORE * cores} (default: one per core)"
        )
    n = min(workers, max(points, 1))
    check_allocation(
        n * WORKER_BYTES,
        f"a local cluster of {n} worker processes",
        "Remedy: fewer workers (--workers N)",
    )
    return n


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None, points: int) -> Iterator[Any]:
    """The Dask client the points run on (None: serially in this process); a local cluster
    started here is shut down on the way out, a scheduler is left running."""
    if scheduler is None and workers == 0:
        yield None
        return
    if scheduler is not None:
        address = check_scheduler_address(scheduler)
        distributed = require("distributed", _PURPOSE)
        try:
            client = distributed.Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise SoftMPCError(
                f"no Dask scheduler answered at {address} within {CONNECT_TIMEOUT:g} s "
                f"({type(exc).__name__}: {exc}); check the address, or run without "
                "--scheduler on a local cluster"
            ) from exc
        with client:
            yield client
        return
    n = check_workers(_cores() if workers is None else workers, points)
    distributed = require("distributed", _PURPOSE)
    with local_cluster(n) as cluster, distributed.Client(cluster) as client:
        client.run(_ignore_interrupts)
        yield client


def _rows(
    study: Study, points: Sequence[StudyPoint], client: Any, *, batch: bool = True
) -> Generator[dict[str, Any], None, None]:
    """The rows of ``points`` as their chunks finish: serially (``client`` None) or on
    ``client``; with ``batch`` False each point is a task of its own (:func:`run_point`)."""
    if client is None:
        if not batch:
            for point in points:
                yield run_point(study, point)
            return
        for chunk in _chunks(points, chunk_size(len(points), 1)):
            yield from run_points(study, chunk)
        return
    distributed = require("distributed", _PURPOSE)
    if batch:
        size = chunk_size(len(points), sum(client.nthreads().values()))
        # one thread per task: the worker processes share the machine's cores
        futures = [
            client.submit(run_points, study, chunk, 1, pure=False)
            for chunk in _chunks(points, size)
        ]
    else:
        futures = [client.submit(run_point, study, p, pure=False) for p in points]
    try:
        for future in distributed.as_completed(futures):
            try:
                rows = future.result()
            except Exception as exc:  # a lost worker or scheduler, not a point's failure
                raise SoftMPCError(
                    f"a Dask task failed outside the simulation ({type(exc).__name__}: "
                    f"{exc}); finished points are kept, rerun with resume"
                ) from exc
            future.release()
            yield from rows if batch else [rows]
    finally:
        client.cancel(futures)


def _chunks(points: Sequence[StudyPoint], size: int) -> list[Sequence[StudyPoint]]:
    """``points`` in consecutive chunks of ``size`` (the last may be shorter)."""
    return [points[i : i + size] for i in range(0, len(points), size)]


def iter_rows(
    study: Study,
    points: Sequence[StudyPoint],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    batch: bool = True,
) -> Generator[dict[str, Any], None, None]:
    """Run ``points`` and yield their rows as they finish (any order).

    The local cluster is shut down when the iterator ends, is closed, or raises (also on
    KeyboardInterrupt); close it with ``contextlib.closing`` if you stop early.

    Args:
        study: the study.
        points: the points to run.
        workers: 0 runs serially in this process; N >= 1 starts a LocalCluster of
            min(N, points) single-threaded worker processes on 127.0.0.1 (no dashboard),
            refused beyond :data:`MAX_WORKERS_PER_CORE` per core; None uses one worker per
            CPU core. Ignored with ``scheduler``.
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``); its
            workers must have softmpc installed. It is left running. A scheduler that does
            not answer within :data:`CONNECT_TIMEOUT` is an error.
        batch: run the points in chunks, each chunk's closed loops together
            (:func:`~softmpc.studies.sweep.point.run_points`); False: each point as a task
            of its own (:func:`~softmpc.studies.sweep.point.run_point`). The rows are the
            same.

    Raises:
        InvalidParameterError: a malformed scheduler address, or workers < 0 or too many.
        SoftMPCError: the scheduler did not answer, or a Dask worker was lost (finished
            rows are already yielded).
        MissingDependencyError: dask.distributed is not installed (and the run is not serial).
    """
    if not points:
        return
    with _client(workers, scheduler, len(points)) as client:
        yield from _rows(study, points, client, batch=batch)


def _cores() -> int:
    """CPU cores this process may run on (the affinity mask, where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def _ignore_interrupts() -> None:
    """Run on each worker of a local cluster: Ctrl-C reaches the whole process group, but
    only the sweep's own process should act on it (it then shuts the cluster down in
    order); a worker interrupted mid-task would print a traceback and die instead."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_study` did.

    Attributes:
        rows: every row of the table, sorted by index.
        files: the files written, by kind (``table_csv``, ``summary_md``, ``heatmap``, ...).
        n_run: points simulated in this call (the rest came from the journal).
        n_failed: rows with status ``"failed"``.
        elapsed: wall time of the simulations of this call [s].
    """

    rows: list[dict[str, Any]]
    files: dict[str, Path]
    n_run: int
    n_failed: int
    elapsed: float


def run_study(
    study: Study,
    out_dir: str | PathLike[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    force: bool = False,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> SweepOutcome:
    """Run a study, journal every row as it finishes, and write the table, summary, figures.

    Args:
        study: the study.
        out_dir: output folder (created); the journal is ``out_dir/journal.jsonl``.
        workers: as :func:`iter_rows`.
        scheduler: as :func:`iter_rows`.
        resume: continue the journal in ``out_dir``, running only missing points.
        force: start over even if a journal exists.
        on_row: called with each new row as it finishes (e.g. a progress bar).
        on_start: called once with (points to run, total points).

    Returns:
        The outcome; its rows equal those of an uninterrupted run.

    Before any point runs (and before anything is written): the output folder must be
    writable (:func:`softmpc._atomic.check_output`), an existing journal allowed
    (:func:`~softmpc.studies.sweep.journal.check_journal`), the scheduler address well
    formed and the number of workers within the machine's cores and memory.

    Raises:
        OutputExistsError: a journal exists and neither resume nor force was given.
        ConfigError: resume with a journal that is damaged or of a different study.
        InvalidParameterError: an output folder that is a file or cannot be written, a
            malformed scheduler address, too many workers.
        SoftMPCError: the scheduler did not answer, or a worker was lost.
    """
    out = check_output(out_dir, kind="folder", replace=False)
    journal = out / JOURNAL_NAME
    done = check_journal(journal, study, resume=resume, force=force)
    todo = [p for p in study.points() if p.index not in done]
    if scheduler is not None:
        check_scheduler_address(scheduler)
    if on_start is not None:
        on_start(len(todo), study.n_points)
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        client = stack.enter_context(_client(workers, scheduler, len(todo))) if todo else None
        fh = stack.enter_context(open_journal(journal, study, resume=resume))
        rows = stack.enter_context(contextlib.closing(_rows(study, todo, client)))
        for row in rows:
            fh.write(json.dumps(row, allow_nan=False) + "\n")
            fh.flush()
            done[row["index"]] = row
            if on_row is not None:
                on_row(row)
    elapsed = time.perf_counter() - start
    table = [done[i] for i in sorted(done)]
    files = write_outputs(study, table, out)
    n_failed = sum(r["status"] == STATUS_FAILED for r in table)
    return SweepOutcome(table, files, len(todo), n_failed, elapsed)
