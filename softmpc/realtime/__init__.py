"""The controller against a device at its own rate (docs/architecture.md, ``realtime/``).

* :mod:`~softmpc.realtime.protocol`: the versioned binary wire protocol (docs/hardware.md).
* :mod:`~softmpc.realtime.device`: the :class:`Device` protocol and :class:`UdpDevice`.
* :mod:`~softmpc.realtime.session`: the device's side of the protocol (sessions, refusals).
* :mod:`~softmpc.realtime.simulated`: :class:`SimulatedDevice`, the plant behind the protocol.
* :mod:`~softmpc.realtime.fixed_step`: the plant over a period in a bounded time.
* :mod:`~softmpc.realtime.faults`: the faults a simulated device reproduces.
* :mod:`~softmpc.realtime.period_times`: what each of a device's periods cost.
* :mod:`~softmpc.realtime.limits`: the command range of an actuator.
* :mod:`~softmpc.realtime.runner`: :func:`control`, the fixed-rate loop.
* :mod:`~softmpc.realtime.options`: :class:`ControlOptions`, the run's settings.
* :mod:`~softmpc.realtime.clock`: the deadlines and the phase lock.
* :mod:`~softmpc.realtime.samples`: the samples accepted, stale and late ones.
* :mod:`~softmpc.realtime.timeline`: the commands written, applied and pending; the echo check.
* :mod:`~softmpc.realtime.supervisor`: the supervisor and the watchdog.
* :mod:`~softmpc.realtime.tolerance`: the delay a controller's linearised loop tolerates.
* :mod:`~softmpc.realtime.fallback`: the supervisor's fallbacks (the static hold, a ramp).
* :mod:`~softmpc.realtime.estimator`: q̇ from sampled q (Kalman, finite difference).
* :mod:`~softmpc.realtime.predictor`: the state when the next command acts (loop delay).
* :mod:`~softmpc.realtime.statistics`: the run's statistics and result.
* :mod:`~softmpc.realtime.log`: the run's CSV log, in the columns ``softmpc fit`` reads.
"""

from softmpc.realtime.clock import realtime_priority
from softmpc.realtime.device import Device, Measurement, UdpDevice, parse_address
from softmpc.realtime.estimator import FiniteDifference, KalmanEstimator
from softmpc.realtime.fallback import RampToSafe, StaticHold, fallback_for
from softmpc.realtime.faults import Faults
from softmpc.realtime.limits import command_limits
from softmpc.realtime.log import RunLog
from softmpc.realtime.options import ControlOptions
from softmpc.realtime.predictor import DelayPredictor
from softmpc.realtime.runner import control
from softmpc.realtime.simulated import SimulatedDevice
from softmpc.realtime.statistics import ControlResult, RunStatistics
from softmpc.realtime.supervisor import SupervisorLimits
from softmpc.realtime.timeline import CommandTimeline
from softmpc.realtime.tolerance import LoopTolerance, loop_tolerance

__all__ = [
    "CommandTimeline",
    "ControlOptions",
    "ControlResult",
    "DelayPredictor",
    "Device",
    "Faults",
    "FiniteDifference",
    "KalmanEstimator",
    "LoopTolerance",
    "Measurement",
    "RampToSafe",
    "RunLog",
    "RunStatistics",
    "SimulatedDevice",
    "StaticHold",
    "SupervisorLimits",
    "UdpDevice",
    "command_limits",
    "control",
    "fallback_for",
    "loop_tolerance",
    "parse_address",
    "realtime_priority",
]
