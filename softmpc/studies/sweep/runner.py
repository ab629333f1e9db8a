"""Running a study's points: serially, on a local Dask cluster, or on a Dask scheduler.

Points run as ``dask.distributed`` tasks (:func:`~softmpc.studies.sweep.point.run_point`),
on a ``LocalCluster`` started for the sweep (workers bound to 127.0.0.1, no dashboard) or
on an existing scheduler. :func:`run_study` appends each finished row to the journal at
once, so an interrupted study loses nothing and ``resume=True`` runs only the missing
points; the rows of a point do not depend on where it ran, so the table is the same
serially or on any number of workers.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import time
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

from softmpc.errors import SoftMPCError
from softmpc.studies.sweep.dependencies import require
from softmpc.studies.sweep.journal import JOURNAL_NAME, open_journal
from softmpc.studies.sweep.point import STATUS_FAILED, run_point
from softmpc.studies.sweep.report import write_outputs
from softmpc.studies.sweep.study import Study, StudyPoint

__all__ = ["SweepOutcome", "iter_rows", "local_cluster", "run_study"]

_PURPOSE = "a sweep on a Dask cluster"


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


def iter_rows(
    study: Study,
    points: Sequence[StudyPoint],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
) -> Generator[dict[str, Any], None, None]:
    """Run ``points`` and yield their rows as they finish (any order).

    The local cluster is shut down when the iterator ends, is closed, or raises (also on
    KeyboardInterrupt); close it with ``contextlib.closing`` if you stop early.

    Args:
        study: the study.
        points: the points to run.
        workers: 0 runs serially in this process; N >= 1 starts a LocalCluster of N
            single-threaded worker processes on 127.0.0.1 (no dashboard); None uses one
            worker per CPU core. Ignored with ``scheduler``.
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``); its
            workers must have softmpc installed. It is left running.

    Raises:
        SoftMPCError: workers < 0, or a Dask worker was lost (finished rows are already
            yielded).
        MissingDependencyError: dask.distributed is not installed (and the run is not serial).
    """
    if not points:
        return
    if scheduler is None and workers == 0:
        for point in points:
            yield run_point(study, point)
        return
    distributed = require("distributed", _PURPOSE)
    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            client = stack.enter_context(distributed.Client(scheduler))
        else:
            n = workers if workers is not None else _cores()
            if n < 0:
                raise SoftMPCError(f"workers must be >= 0, got {n}")
            cluster = stack.enter_context(local_cluster(n))
            client = stack.enter_context(distributed.Client(cluster))
            client.run(_ignore_interrupts)
        futures = [client.submit(run_point, study, p, pure=False) for p in points]
        try:
            for future in distributed.as_completed(futures):
                try:
                    row = future.result()
                except Exception as exc:  # a lost worker or scheduler, not a point's failure
                    raise SoftMPCError(
                        f"a Dask task failed outside the simulation ({type(exc).__name__}: "
                        f"{exc}); finished points are kept, rerun with resume"
                    ) from exc
                future.release()
                yield row
        finally:
            client.cancel(futures)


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

    Raises:
        OutputExistsError: a journal exists and neither resume nor force was given.
        ConfigError: resume with a journal of a different study.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fh, done = open_journal(out / JOURNAL_NAME, study, resume=resume, force=force)
    todo = [p for p in study.points() if p.index not in done]
    if on_start is not None:
        on_start(len(todo), study.n_points)
    start = time.perf_counter()
    with (
        fh,
        contextlib.closing(iter_rows(study, todo, workers=workers, scheduler=scheduler)) as rows,
    ):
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
