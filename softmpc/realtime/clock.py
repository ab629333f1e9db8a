"""The runner's clock: fixed-rate deadlines on the wall clock, locked to the device's phase.

Each period k starts at its deadline start + k Δt: :func:`wait_until` sleeps to just
before it (:data:`SPIN`) and spins the rest. With ``sync`` (:class:`PeriodClock`) the
deadlines follow the device's samples: a period that finds no new sample polls for one
up to :data:`SYNC_WAIT` periods and moves the following deadlines towards its arrival (by
half the wait); a period that found one waiting moves them earlier by :data:`SYNC_CREEP`
periods. The loop then reads each sample just after it arrives, and its command reaches
the device within the same device period. :func:`realtime_priority` puts the process under
the real-time scheduler.
"""

from __future__ import annotations

import time

from softmpc.errors import InvalidParameterError
from softmpc.realtime.device import Device, Measurement

__all__ = ["SPIN", "SYNC_CREEP", "SYNC_WAIT", "PeriodClock", "realtime_priority", "wait_until"]

SPIN = 2e-4
"""How long before a deadline the runner stops sleeping and spins [s]."""

SYNC_WAIT = 0.5
"""With ``sync``, how long after its deadline a period waits for a sample, in periods."""

SYNC_CREEP = 1e-3
"""With ``sync``, how far the deadlines creep earlier each period that found a sample
waiting, in periods (a period that waited moves them later by half the wait)."""


def wait_until(deadline: float) -> float:
    """Sleep, then spin, until the perf_counter clock reaches ``deadline``; returns the time."""
    clock = time.perf_counter
    remaining = deadline - clock()
    if remaining > SPIN:
        time.sleep(remaining - SPIN)
    while (now := clock()) < deadline:
        pass
    return now


def _batch(device: Device) -> tuple[Measurement | None, list[Measurement]]:
    """The device's newest sample and every sample of the read, oldest first."""
    newest = device.read()
    batch = getattr(device, "samples", None) or ([] if newest is None else [newest])
    return newest, batch


class PeriodClock:
    """The deadlines of a run at period ``dt`` [s], phase-locked with ``sync`` (module
    docstring)."""

    def __init__(self, dt: float, sync: bool) -> None:
        self.dt, self.sync = dt, sync
        self.start = time.perf_counter() + dt
        self.origin = self.start
        """The run's clock starts here (``start`` moves with ``sync``)."""

    def deadline(self, k: int) -> float:
        """Period k's deadline [s, perf_counter]."""
        return self.start + k * self.dt

    def read(
        self, device: Device, deadline: float, began: float
    ) -> tuple[list[Measurement], float]:
        """The samples of this period's read and when it got them [s, perf_counter].

        With ``sync`` a read that finds nothing polls until :data:`SYNC_WAIT` periods after
        the deadline and moves the phase towards the arrival; one that finds a sample moves
        it earlier by :data:`SYNC_CREEP` periods."""
        _, batch = _batch(device)
        read_at = began
        if not self.sync:
            return batch, read_at
        if batch:
            self.start -= SYNC_CREEP * self.dt
            return batch, read_at
        give_up = deadline + SYNC_WAIT * self.dt
        clock = time.perf_counter
        while not batch and (read_at := clock()) < give_up:
            time.sleep(0)  # let a device thread in this process run (the GIL)
            _, batch = _batch(device)
        if batch:
            self.start += 0.5 * (read_at - began)
        return batch, read_at


def realtime_priority(priority: int) -> None:
    """Run this process under the real-time FIFO scheduler at ``priority`` (1-99, Linux).

    A process at real-time priority is not preempted by ordinary ones (the kernel still
    leaves them 5 % of each second by default), which is what keeps a loop's deadlines on
    a machine busy with other work.

    Raises:
        InvalidParameterError: a priority outside 1-99, or the system refuses it (not
            Linux, or no permission: root or CAP_SYS_NICE / an rtprio limit is needed).
    """
    import os

    if isinstance(priority, bool) or not isinstance(priority, int) or not 1 <= priority <= 99:
        raise InvalidParameterError(f"priority must be an integer in [1, 99], got {priority!r}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        raise InvalidParameterError(
            f"priority {priority} needs the real-time scheduler (Linux, root or CAP_SYS_NICE): "
            f"{exc}"
        ) from None
