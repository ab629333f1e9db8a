"""The settings of a real-time run, validated once: :class:`ControlOptions`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from softmpc._validation import positive, positive_int
from softmpc.errors import InvalidParameterError
from softmpc.realtime.supervisor import SupervisorLimits

__all__ = ["CONFIRM_TIME", "ControlOptions"]

CONFIRM_TIME = 0.05
"""How long the runner waits for the device to echo the safe command at the end [s]."""


def _limit(value: npt.ArrayLike | None, n_u: int, default: float, name: str) -> np.ndarray:
    if value is None:
        return np.full(n_u, default)
    try:
        array = np.broadcast_to(np.asarray(value, float), (n_u,)).copy()
    except ValueError:
        raise InvalidParameterError(
            f"{name} must be a number or {n_u} numbers, got {np.shape(value)}"
        ) from None
    if np.isnan(array).any():
        raise InvalidParameterError(f"{name} must not be NaN, got {array.tolist()}")
    return array


@dataclass(frozen=True, eq=False)
class ControlOptions:
    """How :func:`~softmpc.realtime.runner.control` runs.

    Attributes:
        n: number of segments.
        n_u: size of the command.
        t_final: duration [s].
        rate: the control rate 1/Δt [Hz].
        delay_periods: the commands taken as pending at a fresh sample when the device
            does not echo the command it held (with the echo they are counted); it must
            be the device's actual delay (docs/hardware.md).
        torque_input: the command is the torque (the estimator's model takes it as input).
        safe_command: what the watchdog and any failure send (default zeros), (n_u,).
        command_min: lower limit of each command (scalar or (n_u,)), or None.
        command_max: upper limit, or None.
        watchdog_periods: periods without a valid measurement after which the runner
            sends the safe command and stops.
        supervisor: what the supervisor tolerates before it switches to the fallback
            (:class:`~softmpc.realtime.supervisor.SupervisorLimits`), or None: no
            supervisor.
        collect_garbage: let Python's cyclic garbage collector run during the loop
            (default: frozen and disabled for the loop, enabled again after).
        sync: lock the loop's phase to the device's samples
            (:class:`~softmpc.realtime.clock.PeriodClock`).
        confirm_time: how long to wait at the end for the device to echo the safe
            command [s].

    Raises:
        InvalidParameterError: a non-positive rate or duration, a negative delay, a
            watchdog of less than one period, limits out of order.
    """

    n: int
    n_u: int
    t_final: float
    rate: float = 1000.0
    delay_periods: int = 0
    torque_input: bool = True
    safe_command: npt.ArrayLike | None = None
    command_min: npt.ArrayLike | None = None
    command_max: npt.ArrayLike | None = None
    watchdog_periods: int = 20
    supervisor: SupervisorLimits | None = None
    collect_garbage: bool = False
    sync: bool = False
    confirm_time: float = CONFIRM_TIME
    safe: np.ndarray = field(init=False, repr=False)
    low: np.ndarray = field(init=False, repr=False)
    high: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        positive_int(self.n, "n")
        positive_int(self.n_u, "n_u")
        positive(self.rate, "rate", "Hz")
        positive(self.t_final, "t_final", "s")
        positive_int(self.watchdog_periods, "watchdog_periods")
        if (
            isinstance(self.delay_periods, bool)
            or not isinstance(self.delay_periods, int)
            or (self.delay_periods < 0)
        ):
            raise InvalidParameterError(
                f"delay_periods must be an integer >= 0, got {self.delay_periods!r}"
            )
        safe = _limit(self.safe_command, self.n_u, 0.0, "safe_command")
        if not np.isfinite(safe).all():
            raise InvalidParameterError(f"safe_command must be finite, got {safe.tolist()}")
        low = _limit(self.command_min, self.n_u, -np.inf, "command_min")
        high = _limit(self.command_max, self.n_u, np.inf, "command_max")
        if not np.all(low <= high):
            raise InvalidParameterError(
                f"command_min must be <= command_max, got {low.tolist()} and {high.tolist()}"
            )
        object.__setattr__(self, "safe", safe)
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @property
    def dt(self) -> float:
        """The control period [s]."""
        return 1.0 / self.rate

    @property
    def steps(self) -> int:
        """The periods of the run."""
        return round(self.t_final * self.rate)
