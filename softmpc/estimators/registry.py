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

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from softmpc._validation import did_you_mean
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


class EstimatorRegistry(Mapping[str, EstimatorEntry]):
    """Name -> :class:`EstimatorEntry`, in registration order."""

    def __init__(self) -> None:
        self._entries: dict[str, EstimatorEntry] = {}

    def add(
        self, name: str, *, label: str, adapts: bool = False, description: str = ""
    ) -> Callable[[EstimatorBuilder], EstimatorBuilder]:
        """Decorator registering ``build`` under ``name`` (a name is registered once)."""

        def register(build: EstimatorBuilder) -> EstimatorBuilder:
            if name in self._entries:
                raise RuntimeError(f"estimator {name!r} is registered twice")  # a code bug
            self._entries[name] = EstimatorEntry(name, label, build, adapts, description)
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

    def __getitem__(self, name: str) -> EstimatorEntry:
        try:
            return self._entries[name]
        except KeyError:
            known = list(self._entries)
            raise InvalidParameterError(
                f"estimator must be one of {known}, got {name!r}{did_you_mean(name, known)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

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
