"""The controller against a device at its own rate (DESIGN.md: ``realtime/``).

* :mod:`~softmpc.realtime.protocol`: the versioned binary wire protocol (docs/hardware.md).
* :mod:`~softmpc.realtime.device`: the :class:`Device` protocol and :class:`UdpDevice`.
* :mod:`~softmpc.realtime.simulated`: :class:`SimulatedDevice`, the plant behind the protocol.
* :mod:`~softmpc.realtime.runner`: :func:`control`, the fixed-rate loop with its watchdog.
* :mod:`~softmpc.realtime.estimator`: q̇ from sampled q (Kalman, finite difference).
* :mod:`~softmpc.realtime.predictor`: the state when the next command acts (loop delay).
* :mod:`~softmpc.realtime.log`: the run's CSV log, in the columns ``softmpc fit`` reads.
"""

from softmpc.realtime.device import Device, Measurement, UdpDevice, parse_address
from softmpc.realtime.estimator import FiniteDifference, KalmanEstimator
from softmpc.realtime.log import RunLog
from softmpc.realtime.predictor import CommandTimeline, DelayPredictor
from softmpc.realtime.runner import ControlResult, RunStatistics, command_limits, control
from softmpc.realtime.simulated import SimulatedDevice

__all__ = [
    "CommandTimeline",
    "ControlResult",
    "DelayPredictor",
    "Device",
    "FiniteDifference",
    "KalmanEstimator",
    "Measurement",
    "RunLog",
    "RunStatistics",
    "SimulatedDevice",
    "UdpDevice",
    "command_limits",
    "control",
    "parse_address",
]
