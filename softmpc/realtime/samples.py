"""The runner's view of the samples: the estimator fed in order, stale ones refused, late
ones measured.

:meth:`SampleStream.accept` takes each valid sample a read returned, oldest first: a sample
whose time stamp is not after the last one's is stale (counted as late, not used); the
others feed the estimator (q̇ when the device gives none; the estimator predicts over lost
samples), each with the command that acted before it (the device's echo, else the runner's
guess) and, for an estimator that measures pressures, the sample's z, and are measured for
lateness: a sample's age on the runner's clock beyond the link's smallest age
(:attr:`SampleStream.smallest_age`, relaxing upwards by :data:`DRIFT` periods a sample for
clock drift and following a sudden drop by only a tenth of a period per sample, a glitch),
in periods. A sample more than :data:`LATE` periods late is counted late. Each estimator
update is timed (:attr:`SampleStream.update_times`).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from softmpc.realtime.device import Measurement

__all__ = ["DRIFT", "LATE", "SampleStream"]

LATE = 0.5
"""A sample read more than this many periods after the link's smallest age is late."""

DRIFT = 1e-3
"""How fast the smallest age relaxes upwards, per sample, in periods (clock drift; a delay
that stays is no longer late after about 1/DRIFT samples)."""


class SampleStream:
    """The samples the runner accepted, the estimate, the lateness (module docstring).

    Args:
        n: number of segments.
        dt: the control period [s].
        estimator: gives q̇ when the device does not (``update``/``predict``), or None.
    """

    def __init__(self, n: int, dt: float, estimator: Any) -> None:
        self.n, self.dt, self.estimator = n, dt, estimator
        self._measures_z = bool(getattr(estimator, "measures_pressure", False))
        self.last: Measurement | None = None
        """The newest accepted sample."""
        self.estimate: tuple[np.ndarray, np.ndarray] | None = None
        """(q, q̇) of the newest accepted sample."""
        self.smallest_age = math.inf
        self.lateness = 0.0
        """The newest accepted sample's age beyond the smallest [periods]."""
        self.late = 0
        """Samples late (or stale) so far."""
        self.update_times: list[float] = []
        """The estimator's ``update`` time of each sample it estimated [s]."""

    def accept(self, m: Measurement, now: float, held: np.ndarray) -> bool:
        """Take a sample read at ``now`` [s, the run's clock]; False when it is stale.

        ``held`` is the runner's guess of the command held before the sample, for a device
        that does not echo it."""
        last = self.last
        if last is not None and m.timestamp <= last.timestamp:
            self.late += 1
            return False
        age = now - m.timestamp
        self.lateness = 0.0
        if last is not None:  # the first sample may predate the device's clock (its hello)
            smallest = self.smallest_age
            # the smallest age seen, relaxing upwards for drift; a sudden drop by more
            # than a tenth of a period per sample is followed only gradually (a glitch)
            self.smallest_age = (
                age if math.isinf(smallest)
                else max(min(smallest + DRIFT * self.dt, age), smallest - 0.1 * self.dt)
            )  # fmt: skip
            self.lateness = (age - self.smallest_age) / self.dt
            if self.lateness > LATE:
                self.late += 1
        if m.dq is None and self.estimator is not None:
            u = m.applied if m.applied is not None else held
            if last is not None:  # lost samples: the estimator predicts over them
                for _ in range(max(0, round((m.timestamp - last.timestamp) / self.dt) - 1)):
                    self.estimator.predict(u)
            began = time.perf_counter()
            if self._measures_z and m.z is not None:
                self.estimate = self.estimator.update(m.q, u, z=m.z)
            else:
                self.estimate = self.estimator.update(m.q, u)
            self.update_times.append(time.perf_counter() - began)
        else:
            self.estimate = (m.q, m.dq if m.dq is not None else np.zeros(self.n))
        self.last = m
        return True
