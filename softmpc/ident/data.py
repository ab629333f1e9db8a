"""Measured records for identification: loading, checking and splitting.

A :class:`Record` holds one uniformly sampled stretch of measurements: the sample times
t [s], the bending angles q [rad], the inputs u held from each sample (torques [N·m] for an
ideal-torque arm, the actuator's commands otherwise, e.g. pressures [Pa]) and, optionally,
the measured rates q̇ [rad/s]. :func:`load_records` reads the CSV that
:meth:`softmpc.SimulationResult.save_csv` writes (or any CSV with the columns ``t``,
``q1..qn`` and ``tau1..taun`` or ``u1..u<m>``; ``dq1..dqn`` used if present, other columns
ignored) and the NPZ of :meth:`~softmpc.SimulationResult.save_npz`.

Sampling: the period is the median interval; intervals within :data:`JITTER` of it are
accepted (the input is replayed on the nominal grid); an interval close to a whole number
(>= 2) of periods is a gap, which splits the record into stretches fitted separately; any
other interval is refused.
"""

from __future__ import annotations

import csv
import itertools
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softmpc.errors import DataError
from softmpc.io import is_recording
from softmpc.model.arm import SoftArm

__all__ = [
    "JITTER",
    "Record",
    "as_records",
    "input_columns",
    "load_records",
    "split_at_gaps",
]

JITTER = 0.01
"""Largest accepted deviation of a sampling interval from the period (relative)."""


@dataclass(frozen=True)
class Record:
    """One uniformly sampled stretch of measurements.

    Attributes:
        t: sample times, shape (N,), [s].
        q: measured bending angles, shape (N, n), [rad].
        u: input held from each sample, shape (N, m), [N·m] or the actuator's units.
        dq: measured bending rates, shape (N, n), [rad/s], or None.
        source: where the record came from (a file name), for messages and reports.
    """

    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    dq: np.ndarray | None = None
    source: str = "data"

    @property
    def period(self) -> float:
        """The sampling period Δt [s] (median interval)."""
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """The record's length, the last time minus the first [s]."""
        return float(self.t[-1] - self.t[0])

    def part(self, start: int, stop: int) -> Record:
        """Samples ``start:stop`` as a record."""
        dq = None if self.dq is None else self.dq[start:stop]
        return Record(self.t[start:stop], self.q[start:stop], self.u[start:stop], dq, self.source)


def input_columns(arm: SoftArm) -> tuple[str, int]:
    """The input columns' prefix and count for ``arm``: ("tau", n) or ("u", n_inputs)."""
    if arm.actuator is None:
        return "tau", arm.n_segments
    return "u", arm.actuator.for_segments(arm.n_segments).n_inputs


def load_records(
    paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], arm: SoftArm
) -> list[Record]:
    """Read one or several data files (CSV or NPZ) for ``arm``, checked and split at gaps.

    Args:
        paths: a file or a sequence of files (fitted jointly).
        arm: the arm the data were measured on (its segment count and input size).

    Returns:
        The records, each uniformly sampled (a file with gaps gives several).

    Raises:
        DataError: a missing or unreadable file, missing columns, columns for another arm
            size, non-finite or non-increasing times, NaN samples, irregular sampling.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    records: list[Record] = []
    for path in paths:
        records += as_records(_read_file(Path(path), arm), arm)
    if not records:
        raise DataError("no data files given")
    return records


def as_records(data: object, arm: SoftArm) -> list[Record]:
    """``data`` as checked records: a Record, a SimulationResult, a path, or a sequence.

    Raises:
        DataError: as :func:`load_records`; a value of another kind.
    """
    if isinstance(data, (str, os.PathLike)):
        return load_records(data, arm)
    if isinstance(data, Record):
        return split_at_gaps(_checked(data, arm))
    if hasattr(data, "save_npz") and hasattr(data, "tau"):  # a SimulationResult
        return split_at_gaps(_checked(_from_result(data, arm, "result"), arm))
    if isinstance(data, Iterable) and not isinstance(data, (bytes, np.ndarray)):
        records: list[Record] = []
        for item in data:
            records += as_records(item, arm)
        if not records:
            raise DataError("data is empty: give at least one record or file")
        return records
    raise DataError(
        "data must be a file path, a Record, a SimulationResult or a sequence of them, got "
        f"{type(data).__name__}"
    )


def _from_result(result: Any, arm: SoftArm, source: str) -> Record:
    prefix, _ = input_columns(arm)
    u = result.tau if prefix == "tau" else result.u
    if u is None:
        raise DataError(
            f"{source}: the arm has an actuator ({type(arm.actuator).__name__}), so the data "
            "need its commands u, but this result was recorded with the ideal torque input"
        )
    t, q = np.asarray(result.t, float), np.asarray(result.q, float)
    return Record(t, q, np.asarray(u, float), np.asarray(result.dq, float), source)


def _read_file(path: Path, arm: SoftArm) -> Record:
    if is_recording(path):  # an MCAP file or a ROS 2 bag folder
        from softmpc.io.ros_record import read_record

        return read_record(path, arm)
    if not path.is_file():
        raise DataError(f"{path}: data file not found")
    if path.suffix.lower() == ".npz":
        from softmpc.sim.result import SimulationResult

        try:
            result = SimulationResult.load_npz(path)
        except (OSError, KeyError, ValueError) as exc:
            raise DataError(
                f"{path}: not an NPZ written by SimulationResult.save_npz ({exc})"
            ) from exc
        return _from_result(result, arm, path.name)
    return _read_csv(path, arm)


def _read_csv(path: Path, arm: SoftArm) -> Record:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            # '#' lines are metadata (the real-time runner's log), not rows
            rows = list(csv.reader(line for line in fh if not line.startswith("#")))
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read the CSV file ({exc})") from exc
    if not rows:
        raise DataError(f"{path}: the CSV file is empty")
    header = [name.strip() for name in rows[0]]
    index = {name: i for i, name in enumerate(header)}
    n = arm.n_segments
    prefix, m = input_columns(arm)
    q_names = [f"q{i + 1}" for i in range(n)]
    u_names = [f"{prefix}{i + 1}" for i in range(m)]
    missing = [c for c in ("t", *q_names, *u_names) if c not in index]
    if missing:
        raise DataError(
            f"{path.name}: missing column(s) {', '.join(missing)} (the arm has {n} segments "
            f"and {m} inputs {prefix}1..{prefix}{m}; found columns {', '.join(header)})"
        )
    for extra, size in ((f"q{n + 1}", n), (f"{prefix}{m + 1}", m)):
        if extra in index:
            raise DataError(
                f"{path.name}: column {extra} found, but the arm has {size} "
                f"{'segments' if extra.startswith('q') else 'inputs'}: data for another arm?"
            )
    dq_names = [f"dq{i + 1}" for i in range(n)]
    wanted = ["t", *q_names, *u_names] + (dq_names if all(c in index for c in dq_names) else [])
    table = np.empty((len(rows) - 1, len(wanted)))
    for r, row in enumerate(rows[1:]):
        for c, name in enumerate(wanted):
            try:
                cell = row[index[name]].strip()
                table[r, c] = float(cell) if cell else np.nan
            except (IndexError, ValueError):
                raise DataError(
                    f"{path.name}: row {r + 2}, column {name}: expected a number, got "
                    f"{row[index[name]] if index[name] < len(row) else 'nothing'!r}"
                ) from None
    dq = table[:, 1 + n + m :] if len(wanted) > 1 + n + m else None
    return Record(table[:, 0], table[:, 1 : 1 + n], table[:, 1 + n : 1 + n + m], dq, path.name)


def _checked(record: Record, arm: SoftArm) -> Record:
    n = arm.n_segments
    _, m = input_columns(arm)
    src = record.source
    t = np.asarray(record.t, dtype=float)
    q = np.asarray(record.q, dtype=float)
    u = np.asarray(record.u, dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    if u.ndim == 1:
        u = u[:, None]
    if t.ndim != 1 or q.shape != (t.shape[0], n) or u.shape != (t.shape[0], m):
        raise DataError(
            f"{src}: expected t (N,), q (N, {n}) and u (N, {m}) for an arm of {n} segments "
            f"and {m} inputs, got {t.shape}, {q.shape} and {u.shape}"
        )
    if t.shape[0] < 3:
        raise DataError(f"{src}: a record needs at least 3 samples, got {t.shape[0]}")
    if not np.all(np.isfinite(t)):
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        raise DataError(f"{src}: time must be finite, got t = {t[k]} at sample {k}")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0])
        raise DataError(
            f"{src}: time must be strictly increasing, got t = {float(t[k])!r} s then "
            f"{float(t[k + 1])!r} s "
            f"at samples {k} and {k + 1}"
        )
    dq = None if record.dq is None else np.asarray(record.dq, dtype=float).reshape(q.shape)
    for name, values in (("q", q), ("u", u), ("dq", dq)):
        if values is not None and not np.all(np.isfinite(values)):
            k, j = (int(v[0]) for v in np.nonzero(~np.isfinite(values)))
            raise DataError(
                f"{src}: {name}{j + 1} is not finite ({values[k, j]}) at sample {k} "
                f"(t = {t[k]:.6g} s); drop those rows (a gap is handled) or fill them"
            )
    return Record(t, q, u, dq, src)


def split_at_gaps(record: Record) -> list[Record]:
    """``record`` split where samples are missing (an interval of 2 or more periods).

    Raises:
        DataError: an interval that is neither one period (to :data:`JITTER`) nor a gap of
            a whole number of periods (non-uniform sampling).
    """
    steps = np.diff(record.t)
    period = float(np.median(steps))
    ratio = steps / period
    whole = np.round(ratio)
    off = np.abs(ratio - whole) > JITTER * np.maximum(whole, 1.0)
    if np.any(off):
        k = int(np.flatnonzero(off)[0])
        raise DataError(
            f"{record.source}: non-uniform sampling: the interval after t = {record.t[k]:.6g} s "
            f"is {steps[k]:.6g} s, the period is {period:.6g} s; resample the log to a fixed "
            "period first (e.g. numpy.interp onto numpy.arange(t0, t1, dt))"
        )
    cuts = [0, *(int(k) + 1 for k in np.flatnonzero(whole >= 2)), record.t.shape[0]]
    return [record.part(a, b) for a, b in itertools.pairwise(cuts) if b - a >= 3]
