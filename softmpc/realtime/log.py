"""The real-time runner's log: a CSV in the columns ``softmpc fit`` reads, flushed per row.

Columns: ``t`` (the period's nominal time k Δt [s]), ``q1..qn`` [rad] (the measurement
used), ``dq1..dqn`` [rad/s] (only when the device measures q̇), ``q_ref1..q_refn`` [rad],
the command (``tau1..taun`` [N·m] for the ideal torque input, else ``u1..u<n_u>``),
``q_est1..q_estn`` and ``dq_est1..dq_estn`` (the estimator's output), and the timing:
``t_wall`` (the period's start on the wall clock from the run's start [s]), ``latency``
(read → write [s]), ``jitter`` (start behind the deadline [s]) and ``fresh`` (1: a new
measurement arrived this period; 0: q is the last one). Metadata and events are ``#``
comment lines: the settings before the header, events as they happen, the summary at
the end. Every row is flushed as written, so a crash keeps the log up to it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RunLog"]


class RunLog:
    """A CSV log written row by row (module docstring).

    Args:
        path: the file to write (replaced if it exists).
        n: number of segments.
        n_u: size of the command.
        torque_input: the command is the torque (columns ``tau``) rather than ``u``.
        measured_dq: the device measures q̇ (columns ``dq``).
        metadata: settings written as ``# key: value`` lines before the header.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        n: int,
        n_u: int,
        torque_input: bool,
        measured_dq: bool,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        self.path = Path(path)
        self.measured_dq = measured_dq
        command = "tau" if torque_input else "u"
        names = ["t", *(f"q{i + 1}" for i in range(n))]
        if measured_dq:
            names += [f"dq{i + 1}" for i in range(n)]
        names += [f"q_ref{i + 1}" for i in range(n)]
        names += [f"{command}{i + 1}" for i in range(n_u)]
        names += [f"q_est{i + 1}" for i in range(n)] + [f"dq_est{i + 1}" for i in range(n)]
        names += ["t_wall", "latency", "jitter", "fresh"]
        self.columns = names
        self._fh = self.path.open("w", encoding="utf-8", newline="")
        for key, value in (metadata or {}).items():
            self._fh.write(f"# {key}: {json.dumps(value)}\n")
        self._fh.write(",".join(names) + "\n")
        self._fh.flush()

    def row(
        self,
        t: float,
        q: np.ndarray,
        dq: np.ndarray | None,
        q_ref: np.ndarray,
        u: np.ndarray,
        q_est: np.ndarray,
        dq_est: np.ndarray,
        timing: tuple[float, float, float, bool],
    ) -> None:
        """One period's row (``dq`` None: the estimate stands in, when q̇ columns exist)."""
        values: list[float] = [t, *q]
        if self.measured_dq:
            values += list(dq_est if dq is None else dq)
        values += [*q_ref, *u, *q_est, *dq_est, timing[0], timing[1], timing[2]]
        cells = [repr(float(v)) for v in values] + ["1" if timing[3] else "0"]
        self._fh.write(",".join(cells) + "\n")
        self._fh.flush()

    def event(self, text: str) -> None:
        """An event (e.g. the watchdog's) as a comment line."""
        self._fh.write(f"# event: {json.dumps(text)}\n")
        self._fh.flush()

    def finish(self, summary: dict[str, Any], stopped_by: str | None) -> None:
        """The summary as comment lines; closes the file."""
        if self._fh.closed:
            return
        self._fh.write(f"# summary: {json.dumps(summary)}\n")
        self._fh.write(f"# stopped_by: {json.dumps(stopped_by)}\n")
        self._fh.close()

    def close(self) -> None:
        """Close the file (idempotent)."""
        self._fh.close()
