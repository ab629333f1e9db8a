"""The commands the runner wrote, which of them the device has applied, and when.

A device holds each command from its first period boundary after the command arrived,
and its echo (the sequence number and values of the command it held over the interval
that ended at the sample) tells which commands it had not applied yet at the sample:
those written after the echoed one, each taken as held for one period, in order. The
count is the loop's delay, measured each sample, not assumed (after a stall of the
runner nothing is pending: the device held the last command over the stall, and the
sample shows it). Without an echo the latest ``assumed_delay`` commands are taken as
pending at a fresh sample, one more for every period without a sample.

:class:`CommandTimeline` also checks the echo: a sequence number the runner never wrote,
values other than those it wrote under that number, or a command older than the ones it
keeps (the device has ignored every recent command) is an alarm
(:class:`~softmpc.errors.DeviceError`; the runner stops with the safe command).
And it measures how wrong the prediction's timing was: a command written after the sample
of period index i (its time stamp over the period) with p commands pending is predicted to
act over the interval ending at period i + p + 1; the sample that first echoes it says
when it did (:attr:`CommandTimeline.timing_error`, in periods: positive when it acted later
than predicted; after lost samples, the smallest error the samples allow).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from softmpc.errors import DeviceError
from softmpc.realtime.protocol import newer

__all__ = ["HISTORY", "MAX_DELAY", "CommandTimeline"]

MAX_DELAY = 20
"""The most pending commands the timeline keeps (a longer delay is a stall: predict no further)."""

HISTORY = 1024
"""The commands kept to check the echo against."""


class CommandTimeline:
    """The commands written and which of them the device had not applied at the sample.

    Args:
        assumed_delay: the latest commands taken as pending at a fresh sample when the
            device does not echo what it held.
    """

    def __init__(self, assumed_delay: int = 0) -> None:
        self.assumed_delay = assumed_delay
        self.sent: deque[tuple[int, np.ndarray, int | None]] = deque(maxlen=HISTORY)
        """(sequence, command, predicted sample) of the latest commands, oldest first."""
        self.pending: list[np.ndarray] = []
        """The commands still to be applied after the newest sample, oldest first."""
        self.timing_error: int | None = None
        """The newest applied command's timing error [periods] (None: none measured)."""
        self._echoed: int | None = None
        self._sample: int | None = None
        self._previous: int | None = None

    @property
    def last_written(self) -> int | None:
        """The newest command's sequence number (None: none written)."""
        return self.sent[-1][0] if self.sent else None

    def written(self, sequence: int, command: np.ndarray) -> None:
        """The runner wrote ``command`` as packet ``sequence``: pending until echoed."""
        predicted = None if self._sample is None else self._sample + len(self.pending) + 1
        self.sent.append((sequence % 2**32, command, predicted))  # as on the wire
        if len(self.pending) < MAX_DELAY:
            self.pending.append(command)

    def assumed_held(self) -> np.ndarray | None:
        """Without an echo, the command taken as held before a fresh sample: the one
        written just before the ``assumed_delay`` latest (None: none written yet)."""
        index = len(self.sent) - 1 - self.assumed_delay
        return self.sent[index][1] if index >= 0 else None

    def fresh(
        self,
        applied_sequence: int | None,
        applied: np.ndarray | None = None,
        sample_index: int | None = None,
    ) -> None:
        """A fresh sample that echoed ``applied_sequence`` (None: no echo) and ``applied``.

        Raises:
            DeviceError: the echo names a command this runner never wrote (module docstring).
        """
        self._previous, self._sample = self._sample, sample_index
        if applied_sequence is None:
            count = min(self.assumed_delay, len(self.sent))
            self.pending = [c for _, c, _ in list(self.sent)[len(self.sent) - count :]]
            return
        pending: list[np.ndarray] = []
        found: tuple[np.ndarray, int | None] | None = None
        for sequence, command, predicted in reversed(self.sent):  # newest first: few pending
            if not newer(sequence, applied_sequence):
                if sequence == applied_sequence:
                    found = (command, predicted)
                break
            if len(pending) < MAX_DELAY:
                pending.append(command)
        self.pending = pending[::-1]
        if applied_sequence != 0 or len(self.sent) == HISTORY:
            self._check(applied_sequence, applied, sample_index, found)

    def _check(
        self,
        echo: int,
        applied: np.ndarray | None,
        sample: int | None,
        found: tuple[np.ndarray, int | None] | None,
    ) -> None:
        last = self.last_written
        if last is None or newer(echo, last):
            raise DeviceError(
                f"the device applied command {echo}, which this runner never sent (its newest "
                f"is {last}): another sender on the link?"
            )
        if found is None:
            raise DeviceError(
                f"the device holds command {echo}, older than the last {len(self.sent)} this "
                f"runner sent: it has applied none of them"
            )
        command, predicted = found
        if applied is not None and not np.array_equal(applied, command):
            raise DeviceError(
                f"the device applied {applied.tolist()} as command {echo}, which this runner "
                f"sent as {command.tolist()}: another sender on the link?"
            )
        if echo != self._echoed:
            self._echoed = echo
            if predicted is not None and sample is not None:
                # it first acted over an interval after the previous sample's, up to this one
                earliest = sample if self._previous is None else self._previous + 1
                self.timing_error = min(max(predicted, earliest), sample) - predicted
