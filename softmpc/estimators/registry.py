"""The one estimator registry: every estimator by name, with one builder signature.

Each estimator module registers its estimator next to its definition: a class whose
constructor has the builder's signature in one line, any other with a builder::

    ESTIMATORS.add_class("ekf", ExtendedKalmanFilter, label="EKF", adapts=True)

    @ESTIMATORS.add("kalman", label="Kalman")
    def _build(plant, *, dt, noise=1e-3, adapt=(), **settings):
        return LinearEstimator(KalmanEstimator.linearised(...), ...)

Every builder has the signature ``build(plant, *, dt, noise=1e-3, adapt=(), **settings) ->
Estimator``: ``plant`` the model (a :class:`~softmpc.model.plant.Plant` or a
:class:`~softmpc.CurvatureDynamics`), ``dt`` the sample period [s], ``noise`` the
standard deviation of the measured q [rad], ``adapt`` the parameters to adapt online
(:data:`~softmpc.estimators.parameters.ADAPTABLE`; an estimator without a model refuses
any), ``settings`` overrides of the estimator's defaults (its constructor's). This is what
``softmpc control --estimator NAME --adapt NAMES`` and ``simulate(..., estimator=...)``
build through.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from softmpc._registry import Registry
from softmpc.errors import InvalidParameterError
from softmpc.estimators.base import Estimator

__all__ = ["ESTIMATORS", "EstimatorBuilder", "EstimatorEntry", "EstimatorRegistry"]


class EstimatorBuilder(Protocol):
    """``build(plant, *, dt, noise=1e-3, adapt=(), **settings) -> Estimator``."""

    def __call__(
        self,
        plant: Any,
        *,
        dt: float,
        noise: float = 1e-3,
        adapt: Sequence[str] = (),
        **settings: Any,
    ) -> Estimator: ...


@dataclass(frozen=True)
class EstimatorEntry:
    """One registered estimator.

    Attributes:
        name: the registry key and command-line name (``"ekf"``).
        label: the name in figures and tables (``"EKF"``).
        build: the builder (module docstring).
        adapts: whether it can adapt parameters (``adapt=...``).
        description: one line for the command line's help and the docs.
    """

    name: str
    label: str
    build: EstimatorBuilder
    adapts: bool
    description: str


class EstimatorRegistry(Registry[EstimatorEntry]):
    """Name -> :class:`EstimatorEntry`, in registration order."""

    def __init__(self) -> None:
        super().__init__("estimator")

    def add(
        self, name: str, *, label: str, adapts: bool = False, description: str = ""
    ) -> Callable[[EstimatorBuilder], EstimatorBuilder]:
        """Decorator registering ``build`` under ``name`` (a name is registered once)."""

        def register(build: EstimatorBuilder) -> EstimatorBuilder:
            self._register(name, EstimatorEntry(name, label, build, adapts, description))
            return build

        return register

    def add_class(
        self, name: str, cls: type, *, label: str, adapts: bool = False, description: str = ""
    ) -> None:
        """Register ``cls`` under ``name``, built as ``cls(plant, dt=dt, noise=noise,
        adapt=adapt, **settings)`` (an estimator whose constructor has the builder's
        signature)."""

        def build(
            plant: Any,
            *,
            dt: float,
            noise: float = 1e-3,
            adapt: Sequence[str] = (),
            **settings: Any,
        ) -> Estimator:
            estimator: Estimator = cls(plant, dt=dt, noise=noise, adapt=adapt, **settings)
            return estimator

        self.add(name, label=label, adapts=adapts, description=description)(build)

    def build(
        self,
        name: str,
        plant: Any,
        *,
        dt: float,
        noise: float = 1e-3,
        adapt: str | Sequence[str] = (),
        **settings: Any,
    ) -> Estimator:
        """A fresh estimator ``name`` for ``plant`` at the sample period ``dt`` [s].

        Raises:
            InvalidParameterError: an unknown name (naming the closest), parameters to
                adapt for an estimator that cannot, or a setting it rejects.
        """
        from softmpc.estimators.parameters import parse_adapt

        entry = self[name]
        names = parse_adapt(adapt)
        if names and not entry.adapts:
            adaptive = [n for n, e in self._entries.items() if e.adapts]
            raise InvalidParameterError(
                f"estimator {name!r} cannot adapt parameters (asked for {', '.join(names)}); "
                f"the ones that can: {', '.join(adaptive)}"
            )
        return entry.build(plant, dt=dt, noise=noise, adapt=names, **settings)


ESTIMATORS = EstimatorRegistry()
"""Every estimator softmpc ships, registered by its own module (``estimators/*.py``)."""
