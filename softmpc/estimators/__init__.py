"""Online estimation and adaptation: the state (q, q̇, z) and slowly varying parameters
from the measured curvature and the commands (layer 5, beside ``ident``; docs/estimation.md).

One seam (:mod:`~softmpc.estimators.base`: :class:`Estimator`, :class:`Estimate`), one
registry (:data:`ESTIMATORS`, :mod:`~softmpc.estimators.registry`) and one module per
estimator: :mod:`~softmpc.estimators.ekf` (the extended Kalman filter, optionally adapting
parameters), :mod:`~softmpc.estimators.mhe` (the moving-horizon estimator, the least squares
of ``softmpc fit`` over a sliding window) and :mod:`~softmpc.estimators.linear` (the real-time
loop's finite difference and linear Kalman filter). :mod:`~softmpc.estimators.parameters`
names the adaptable parameters, :mod:`~softmpc.estimators.adapted` is the plant at the
adapted values (also the model a controller is updated with),
:mod:`~softmpc.estimators.feedback` runs an estimator inside :func:`softmpc.simulate`'s loop
and :mod:`~softmpc.estimators.drift` drifts a simulated plant's parameters.

Importing this package imports every estimator module, so the registry is complete.
"""

from softmpc.estimators.adapted import AdaptedModel
from softmpc.estimators.base import Estimate, Estimator
from softmpc.estimators.ekf import ExtendedKalmanFilter
from softmpc.estimators.linear import LinearEstimator
from softmpc.estimators.mhe import MovingHorizonEstimator
from softmpc.estimators.parameters import ADAPTABLE, Adaptation, adaptation, parse_adapt
from softmpc.estimators.registry import ESTIMATORS, EstimatorEntry, EstimatorRegistry

__all__ = [
    "ADAPTABLE",
    "ESTIMATORS",
    "Adaptation",
    "AdaptedModel",
    "Estimate",
    "Estimator",
    "EstimatorEntry",
    "EstimatorRegistry",
    "ExtendedKalmanFilter",
    "LinearEstimator",
    "MovingHorizonEstimator",
    "adaptation",
    "parse_adapt",
]
