"""The estimator seam: what an estimator takes each period and what it gives back.

Each sample period Δt an estimator is given the measured bending angles q (and, where the
chambers have pressure sensors, their pressures z) and the command u that was held over
the period that led to them; it returns the state estimate. ``update(q, u) -> (q̂, q̇̂)`` and
``predict(u)`` (a period whose sample was lost) keep the shape of
:mod:`softmpc.realtime.estimator`'s estimators, so the real-time runner feeds any of them;
:attr:`Estimator.estimate` is the rest: the whole state x̂ = (q̂, q̇̂, ẑ), its covariance,
and the adapted parameters' values and standard deviations, which a log records
(:meth:`Estimate.columns`). :attr:`Estimator.model` is the plant with the adapted values
(:class:`~softmpc.estimators.adapted.AdaptedModel`), which a model-holding controller takes
through its ``update_model``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

__all__ = ["Estimate", "Estimator"]


@dataclass(frozen=True)
class Estimate:
    """An estimator's output at one sample.

    Attributes:
        q: bending angles q̂, shape (n,), [rad].
        dq: bending rates q̇̂, shape (n,), [rad/s].
        z: actuator state ẑ, shape (n_z,) (gauge pressures [Pa]).
        labels: the adapted parameters (``stiffness1``, ...), in order.
        parameters: their estimated values, shape (p,) (SI units; a shared one a factor).
        covariance: the covariance of (q, q̇, z, parameters), shape (nx + p, nx + p), in
            the same units squared; None for an estimator that has none.
    """

    q: np.ndarray
    dq: np.ndarray
    z: np.ndarray
    labels: tuple[str, ...] = ()
    parameters: np.ndarray = field(default_factory=lambda: np.zeros(0))
    covariance: np.ndarray | None = None

    @property
    def std(self) -> np.ndarray | None:
        """Standard deviations of (q, q̇, z, parameters), the covariance's diagonal's root."""
        if self.covariance is None:
            return None
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    def parameter(self, label: str) -> float:
        """The estimated value of the parameter ``label`` (``"stiffness1"``).

        Raises:
            KeyError: no adapted parameter has that label (the message lists them).
        """
        if label not in self.labels:
            raise KeyError(f"no adapted parameter {label!r}; adapted: {list(self.labels)}")
        return float(self.parameters[self.labels.index(label)])

    def columns(self) -> dict[str, float]:
        """The estimate as a log's columns: ``q_est1..``, ``dq_est1..``, ``z_est1..``, one
        per adapted parameter named after it (``stiffness1``), then ``sd_`` + each of these
        names for its standard deviation (absent without a covariance)."""
        names = [
            *(f"q_est{i + 1}" for i in range(self.q.shape[0])),
            *(f"dq_est{i + 1}" for i in range(self.dq.shape[0])),
            *(f"z_est{i + 1}" for i in range(self.z.shape[0])),
            *self.labels,
        ]
        values = np.concatenate((self.q, self.dq, self.z, self.parameters))
        row = {name: float(v) for name, v in zip(names, values, strict=True)}
        std = self.std
        if std is not None:
            row.update({f"sd_{name}": float(s) for name, s in zip(names, std, strict=True)})
        return row


@runtime_checkable
class Estimator(Protocol):
    """What the loops need of an estimator (module docstring)."""

    n: int
    """Size of q."""

    dt: float
    """The sample period Δt [s]."""

    @property
    def labels(self) -> tuple[str, ...]:
        """The adapted parameters' labels (empty when none are adapted)."""
        ...

    def reset(self) -> None:
        """Forget every sample: the next :meth:`update` starts afresh."""
        ...

    def update(
        self, q: npt.ArrayLike, tau: npt.ArrayLike | None = None, *, z: npt.ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """A new sample q [rad] (z: the measured pressures [Pa], if sensed) after the command
        ``tau`` (the plant's command u) was held over the last period; (q̂, q̇̂)."""
        ...

    def predict(self, tau: npt.ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """A period without a sample, the command ``tau`` held over it; (q̂, q̇̂)."""
        ...

    @property
    def estimate(self) -> Estimate:
        """The whole estimate after the last update or prediction."""
        ...

    @property
    def model(self) -> Any:
        """The plant with the adapted values (an AdaptedModel), or None for an estimator
        without a model."""
        ...
