"""The loop's guards: a supervisor that never feeds an unstable loop, and the watchdog.

A controller's loop tolerates a known delay, measured on its linearisation
(:func:`~softmpc.realtime.tolerance.loop_tolerance`; docs/hardware.md has the figures: the
paper's MPC tolerates no period it does not know about). :class:`Supervisor` watches, each
period, what the link does to the loop (:class:`LinkState`) and, when it exceeds what the
controller tolerates (:class:`SupervisorLimits`), hands the command to a fallback that no
delay destabilises (:mod:`~softmpc.realtime.fallback`), says why, and hands it back once
the link has been healthy for :attr:`SupervisorLimits.recovery` seconds (the controller
then starts afresh, ``reset()``). A period is faulty when

* ``delay``: the commands pending at the newest sample, counting the periods since it
  (the loop's delay, from the echo), exceed the limit;
* ``late``: the newest sample's age beyond the link's smallest exceeds the limit [periods],
  or the device flagged it as sent late (it fell behind its clock);
* ``timing``: the device applied the newest command it echoed more periods earlier or
  later than the predictor said than the limit (the predictor compensates the delay it is
  told; this is the part it got wrong);

and the supervisor switches after more than ``grace`` faulty periods in a row, or after
more than ``missed`` periods in a row without a sample. :class:`Watchdog` stays the last
line: after ``limit`` periods without a valid sample it stops the run with the safe
command, supervisor or not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from softmpc._validation import non_negative, positive, positive_int
from softmpc.errors import InvalidParameterError
from softmpc.realtime.tolerance import LoopTolerance

__all__ = ["PREDICTED_DELAY", "RECOVERY", "LinkState", "Supervisor", "SupervisorLimits", "Watchdog"]

RECOVERY = 0.1
"""How long the link must be healthy before the controller gets the command back [s]."""

PREDICTED_DELAY = 10
"""With a predictor, the most pending commands the supervisor lets it predict over
[periods] (half of :data:`~softmpc.realtime.timeline.MAX_DELAY`)."""

MAX_GRACE = 10
"""The most faulty periods in a row the supervisor tolerates [periods]."""

UNTRUSTED_GRACE = 4
"""The grace for a controller whose linearised loop is unstable even without delay (its
linearisation at rest is not the loop's operating point: a command at its limit, an
actuator's lag): it is taken as tolerating no delay, with the paper's MPC's grace."""


@dataclass(frozen=True)
class SupervisorLimits:
    """What the supervisor tolerates before it switches to the fallback (module docstring).

    A period is faulty when the delay, a sample's lateness (or the device's late flag) or
    the prediction's timing error exceeds its limit; the supervisor switches after more
    than ``grace`` faulty periods in a row, or more than ``missed`` periods in a row
    without a sample.

    Attributes:
        missed: periods in a row without a sample (more switches at once).
        delay: commands pending at the sample, counting the periods since it [periods].
        late: a sample's lateness [periods].
        timing: the prediction's timing error [periods] (a larger |error| is a fault).
        grace: faulty periods in a row tolerated.
        recovery: healthy time before switching back [s].
    """

    missed: int
    delay: int
    late: float = 1.0
    timing: int = 0
    grace: int = 0
    recovery: float = RECOVERY

    def __post_init__(self) -> None:
        for name in ("missed", "delay", "timing", "grace"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise InvalidParameterError(f"{name} must be an integer >= 0, got {value!r}")
        non_negative(self.late, "late", "periods")
        non_negative(self.recovery, "recovery", "s")

    @classmethod
    def for_loop(cls, tolerance: LoopTolerance, *, predictor: bool) -> SupervisorLimits:
        """The limits for a controller whose linearised loop tolerates ``tolerance``.

        With d the tolerated delay, ``grace`` is the periods a perturbation takes to double
        under d + 1 periods of delay (at most :data:`MAX_GRACE`, at least 1): how long the
        loop may run with a delay it does not tolerate before it is in danger. Without a
        predictor every pending command is a period of delay the controller does not know
        about (``delay`` d); with one they are compensated up to :data:`PREDICTED_DELAY`,
        and what it gets wrong is the timing error (``timing`` d). ``missed``: d + grace.
        A loop unstable even without delay is taken as tolerating none, with
        :data:`UNTRUSTED_GRACE`.
        """
        tolerated = 0 if tolerance.delay is None else tolerance.delay
        doubling = tolerance.doubling_periods(tolerated + 1)
        grace = MAX_GRACE if math.isinf(doubling) else max(1, min(MAX_GRACE, int(doubling)))
        if tolerance.delay is None:  # unstable at rest already: the linearisation says nothing
            grace = UNTRUSTED_GRACE
        return cls(
            missed=tolerated + grace,
            delay=PREDICTED_DELAY if predictor else tolerated,
            timing=tolerated,
            grace=grace,
        )


@dataclass
class LinkState:
    """What the link did to the loop this period (the supervisor's input).

    Attributes:
        fresh: a new sample came.
        since_sample: periods since the newest sample (0 when fresh).
        delay: commands pending at the newest sample [periods].
        lateness: the newest sample's age beyond the link's smallest [periods].
        device_late: the device flagged the newest sample as sent late.
        timing_error: the prediction's timing error of the newest echoed command
            [periods] (None: not measured).
    """

    fresh: bool
    since_sample: int
    delay: int
    lateness: float = 0.0
    device_late: bool = False
    timing_error: int | None = None


class Supervisor:
    """Switches between the controller and the fallback (module docstring).

    Args:
        limits: what it tolerates.
        dt: the control period [s].
    """

    def __init__(self, limits: SupervisorLimits, dt: float) -> None:
        self.limits = limits
        self.dt = positive(dt, "dt", "s")
        self.recovery_periods = math.ceil(limits.recovery / self.dt - 1e-9)
        self.active = False
        """Whether the fallback commands."""
        self._healthy = 0
        self._faulty = 0

    def fault(self, link: LinkState) -> str | None:
        """What exceeds the limits this period, in words (None: nothing)."""
        limits = self.limits
        if link.delay > limits.delay:
            return f"a delay of {link.delay} periods (tolerated {limits.delay})"
        if link.device_late:
            return "the device sent a sample late (it fell behind its clock)"
        if link.lateness > limits.late:
            return f"a sample {link.lateness:.3g} periods late (tolerated {limits.late:g})"
        if link.timing_error is not None and abs(link.timing_error) > limits.timing:
            return (
                f"the device applied a command {link.timing_error:+d} periods from when the "
                f"predictor said (tolerated {limits.timing})"
            )
        return None

    def update(self, link: LinkState) -> str | None:
        """This period's decision; a line of text when it switched (None: no change)."""
        limits, fault = self.limits, self.fault(link)
        self._faulty = 0 if fault is None else self._faulty + 1
        if not self.active:
            if link.since_sample > limits.missed:
                fault = f"no sample for {link.since_sample} periods (tolerated {limits.missed})"
            elif fault is None or self._faulty <= limits.grace:
                return None
            else:
                fault = f"{fault}, {self._faulty} periods in a row (tolerated {limits.grace})"
            self.active, self._healthy = True, 0
            return f"to the fallback: {fault}"
        healthy = fault is None and link.since_sample <= limits.grace
        self._healthy = self._healthy + 1 if healthy else 0
        if self._healthy < self.recovery_periods:
            return None
        self.active = False
        return f"back to the controller after {self._healthy} healthy periods"


class Watchdog:
    """Stops the run after ``limit`` periods in a row without a valid sample.

    Args:
        limit: the periods (>= 1).
    """

    def __init__(self, limit: int) -> None:
        self.limit = positive_int(limit, "watchdog_periods")
        self.silent = 0
        """Periods in a row without a valid sample."""

    def update(self, fresh: bool) -> bool:
        """Count this period; True when the watchdog engages."""
        self.silent = 0 if fresh else self.silent + 1
        return self.silent >= self.limit
