"""A controller fed by an estimator: what ``simulate(..., estimator=...)`` runs each period.

Each period :class:`EstimatedFeedback` takes the plant's true q (and z), adds the sensor's
noise (Gaussian, σ [rad], seeded), hands the sample and the command it issued the period
before to the estimator (``update(q, u)``), gives a model-holding controller the
estimator's adapted model (``controller.update_model(estimator.model)``, when it adapts and
the controller has that method) and calls the controller with the estimate (q̂, q̇̂) (and
ẑ for a controller that uses the actuator's state). It records every estimate and the
estimator's time per update.

The estimator is any object with the seam of :mod:`softmpc.estimators.base` (``update``,
``predict``, ``reset``, ``estimate``, ``labels``, ``model``): the loops of this layer take it
as such, and :data:`softmpc.estimators.ESTIMATORS` builds one by name.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from softmpc._validation import non_negative
from softmpc.controllers.base import (
    Controller,
    Reference,
    controller_dt,
    objective_of,
    uses_actuator_state,
)
from softmpc.errors import SoftMPCTypeError

__all__ = ["EstimatedFeedback", "adapting", "estimate_columns"]

_SEAM = ("update", "predict", "reset", "estimate", "labels", "model")
"""The attributes an estimator has (the Estimator protocol of softmpc.estimators.base)."""


class EstimatedFeedback:
    """``controller`` on the estimates of ``estimator`` from noisy samples (module docstring).

    Args:
        controller: any controller (``controller(t, q, dq, reference)``).
        estimator: an estimator with the seam's interface (module docstring) at the control
            period.
        noise: σ of the sensor noise added to q [rad] (0: exact samples).
        pressure_noise: σ of the noise added to z [Pa] when the estimator measures z
            (``pressure_noise`` set on it), else unused.
        seed: the noise's seed (the same noise after every reset).
        adapt: hand the controller the estimator's model each period (needs the
            controller's ``update_model``; False: the controller keeps its own model).

    Attributes:
        estimates: the estimate after each period's update.
        update_times: the estimator's wall time of each update [s].
        uses_actuator_state: True (the loop gives z, which the sensor model needs).

    Raises:
        SoftMPCTypeError: an estimator without the seam's interface, or ``adapt`` for a
            controller that has no ``update_model``.
    """

    uses_actuator_state = True

    def __init__(
        self,
        controller: Controller,
        estimator: Any,
        *,
        noise: float = 0.0,
        pressure_noise: float = 0.0,
        seed: int = 0,
        adapt: bool = True,
    ) -> None:
        if not all(hasattr(estimator, name) for name in _SEAM):
            raise SoftMPCTypeError(
                "estimator must implement the Estimator protocol (update, predict, reset, "
                f"estimate, model), got {type(estimator).__name__}"
            )
        self.controller = controller
        self.estimator = estimator
        self.noise = non_negative(noise, "noise", "rad")
        self.pressure_noise = non_negative(pressure_noise, "pressure_noise", "Pa")
        self.seed = seed
        self.adapt = bool(adapt) and adapting(controller, estimator)
        self.dt = controller_dt(controller)
        self._measures_z = bool(getattr(estimator, "measures_pressure", False))
        self._with_z = uses_actuator_state(controller)
        self.reset()

    @property
    def last_objective(self) -> float | None:
        """The controller's ``last_objective`` (None if it has none)."""
        return objective_of(self.controller)

    def reset(self) -> None:
        """Reset the controller and the estimator, restart the noise, forget the records."""
        self.controller.reset()
        self.estimator.reset()
        self._rng = np.random.default_rng(self.seed)
        self._last: np.ndarray | None = None
        self.estimates: list[Any] = []
        self.update_times: list[float] = []

    def __call__(
        self,
        t: float,
        q: np.ndarray,
        dq: np.ndarray,
        reference: Reference,
        z: np.ndarray | None = None,
    ) -> np.ndarray:
        """The controller's command for the estimate of the state (q, q̇, z) at t [s]."""
        del dq  # not measured
        sample = q + self._rng.normal(0.0, self.noise, q.shape) if self.noise else q
        pressures: Any = None
        if self._measures_z and z is not None:
            pressures = z + self._rng.normal(0.0, self.pressure_noise, z.shape)
        start = time.perf_counter()
        q_hat, dq_hat = self.estimator.update(sample, self._last, z=pressures)
        self.update_times.append(time.perf_counter() - start)
        estimate = self.estimator.estimate
        self.estimates.append(estimate)
        if self.adapt:
            self.controller.update_model(self.estimator.model)  # type: ignore[attr-defined]
        if self._with_z:
            u = self.controller(t, q_hat, dq_hat, reference, z=estimate.z)  # type: ignore[call-arg]
        else:
            u = self.controller(t, q_hat, dq_hat, reference)
        self._last = np.array(u, dtype=float)
        return self._last.copy()

    def history(self) -> dict[str, np.ndarray]:
        """The recorded estimates as arrays: ``q``, ``dq``, ``z`` (N, ·), ``parameters``
        (N, p), ``std`` (N, nx + p) (absent without covariances) and ``update_time`` (N,) [s]."""
        out = {
            "q": np.array([e.q for e in self.estimates]),
            "dq": np.array([e.dq for e in self.estimates]),
            "z": np.array([e.z for e in self.estimates]),
            "parameters": np.array([e.parameters for e in self.estimates]),
            "update_time": np.array(self.update_times),
        }
        if self.estimates and self.estimates[0].covariance is not None:
            out["std"] = np.array([e.std for e in self.estimates])
        return out


def estimate_columns(estimates: list[Any], rows: range) -> dict[str, np.ndarray]:
    """The log columns (``Estimate.columns()``) of ``estimates[k]`` for k in ``rows``, then
    the last one repeated (the final sample, where no update is made), as name -> (len + 1,)."""
    table = [estimates[k].columns() for k in rows]
    table.append(table[-1])
    return {name: np.array([row[name] for row in table]) for name in table[0]}


def adapting(controller: object, estimator: Any) -> bool:
    """Whether the loop gives ``controller`` the model of ``estimator`` after each update:
    when the estimator adapts parameters (it has labels and a model).

    Raises:
        SoftMPCTypeError: an adapting estimator and a controller without ``update_model``.
    """
    adapts = getattr(estimator, "model", None) is not None and bool(estimator.labels)
    if adapts and not hasattr(controller, "update_model"):
        raise SoftMPCTypeError(
            f"{type(controller).__name__} has no update_model, so it cannot be given the "
            "adapted model; pass adapt=False to keep its own"
        )
    return adapts
