"""The real-time loop's model-free and linear estimators behind the estimator seam.

:class:`~softmpc.realtime.estimator.FiniteDifference` (a filtered backward difference) and
:class:`~softmpc.realtime.estimator.KalmanEstimator` (a Kalman filter on the arm linearised
about rest, or on a constant-rate model when the command is not a torque) are registered
here as ``finite-difference`` and ``kalman``, wrapped so that they also give the seam's
:class:`~softmpc.estimators.base.Estimate` (the Kalman filter's covariance of (q, q̇); none
for the difference). Neither adapts parameters.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc.estimators.base import Estimate
from softmpc.estimators.registry import ESTIMATORS
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import as_plant
from softmpc.realtime.estimator import FiniteDifference, KalmanEstimator

__all__ = ["LinearEstimator"]


class LinearEstimator:
    """A :mod:`softmpc.realtime.estimator` estimator with the seam's :attr:`estimate`.

    Args:
        inner: a FiniteDifference or a KalmanEstimator.
        n_z: size of the plant's actuator state (not estimated: the estimate's z is empty).
        torque: whether the inner estimator's model takes the command (the linearised
            Kalman filter of an ideal-torque plant); otherwise the command is not passed.

    Attributes:
        n, dt: size of q, sample period [s].
        inner: the wrapped estimator.
    """

    labels: tuple[str, ...] = ()
    model: Any = None

    def __init__(self, inner: FiniteDifference | KalmanEstimator, n_z: int, torque: bool) -> None:
        self.inner = inner
        self.n, self.dt = inner.n, inner.dt
        self._n_z, self._torque = n_z, torque
        self._last = (np.zeros(self.n), np.zeros(self.n))

    def reset(self) -> None:
        """Reset the wrapped estimator."""
        self.inner.reset()
        self._last = (np.zeros(self.n), np.zeros(self.n))

    def update(
        self, q: npt.ArrayLike, tau: npt.ArrayLike | None = None, *, z: npt.ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The wrapped estimator's update (z is not used)."""
        command = None if tau is None or not self._torque else np.asarray(tau, dtype=float)
        self._last = self.inner.update(q, command)
        return self._last

    def predict(self, tau: npt.ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The wrapped estimator's prediction."""
        command = None if tau is None or not self._torque else np.asarray(tau, dtype=float)
        self._last = self.inner.predict(command)
        return self._last

    @property
    def estimate(self) -> Estimate:
        """(q̂, q̇̂) (no z: these estimators do not estimate it); the Kalman filter's
        covariance of (q, q̇)."""
        q, dq = self._last
        covariance = None
        if isinstance(self.inner, KalmanEstimator):
            covariance = np.array(self.inner.P, dtype=float)
        return Estimate(q=q.copy(), dq=dq.copy(), z=np.zeros(0), covariance=covariance)


@ESTIMATORS.add(
    "kalman",
    label="Kalman",
    description="Kalman filter on the arm linearised about rest (a constant-rate model when "
    "the command is not a torque)",
)
def _build_kalman(
    plant: Any, *, dt: float, noise: float = 1e-3, adapt: Sequence[str] = (), **settings: Any
) -> LinearEstimator:
    """KalmanEstimator.linearised for an ideal-torque plant, else KalmanEstimator.kinematic."""
    the_plant = as_plant(plant)
    dynamics = the_plant.dynamics
    if the_plant.ideal_torque and isinstance(dynamics, CurvatureDynamics):
        inner = KalmanEstimator.linearised(dynamics, dt, noise=noise, **settings)
    else:
        inner = KalmanEstimator.kinematic(the_plant.n, dt, noise=noise, **settings)
    return LinearEstimator(
        inner, the_plant.n_z, isinstance(inner, KalmanEstimator) and inner.B is not None
    )


@ESTIMATORS.add(
    "finite-difference",
    label="Finite difference",
    description="backward difference of q, low-pass filtered (no model)",
)
def _build_difference(
    plant: Any, *, dt: float, noise: float = 1e-3, adapt: Sequence[str] = (), **settings: Any
) -> LinearEstimator:
    """FiniteDifference (``noise`` is not used: the filter's cutoff is its setting)."""
    the_plant = as_plant(plant)
    return LinearEstimator(FiniteDifference(the_plant.n, dt, **settings), the_plant.n_z, False)
