"""The backend seam: what a dynamics backend evaluates, and how one is chosen.

A backend evaluates, for a Pinocchio model and its coordinate layout
(:class:`~softmpc.model.layout.CoordinateLayout`: the rigid joints, then each arm's
segments) and float arrays it does not validate (the public
:class:`~softmpc.model.dynamics.RobotDynamics` validates once at its boundary):

    M(q) = Jᵀ B(ξ) J,   h(q, q̇) = Jᵀ RNEA(ξ, J q̇, J̇ q̇) + D q̇ + K q     (eq. (2))
    q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h)                                         (eq. (3))

with ξ = m(q) the layout's mapping (eqs. (4)-(5) on each arm, the identity on the rigid
joints), B from Pinocchio's CRBA and RNEA at ξ̈ = J̇ q̇. A non-finite input gives a
non-finite output (the integrators' range check then reports the state); a finite M(q)
that is not positive definite raises ``numpy.linalg.LinAlgError``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from softmpc._validation import check_allocation
from softmpc.errors import InvalidParameterError, SoftMPCWarning
from softmpc.model.layout import CoordinateLayout

__all__ = [
    "BACKENDS",
    "DATA_BYTES_PER_DOF_CUBED",
    "DynamicsBackend",
    "PeriodStatus",
    "backend_status",
    "check_data_memory",
    "make_backend",
]

DATA_BYTES_PER_DOF_CUBED = 36.0
"""The memory of one ``pinocchio.Data`` per cube of the model's velocity dimension nv
[bytes]: it holds four nv x nv x nv tensors of doubles (the second derivatives of RNEA),
32 nv³ bytes, which dominate from a few tens of joints on; the rest is a margin
(docs/errors.md)."""


def check_data_memory(model: Any, what: str) -> None:
    """Refuse, before any is created, Pinocchio data for ``model`` that would not fit.

    A model's front end holds two ``pinocchio.Data`` (its own and its backend's), each
    :data:`DATA_BYTES_PER_DOF_CUBED` x nv³ bytes.

    Args:
        model: the ``pinocchio.Model``.
        what: the message's subject (``"the dynamics of a 200-segment arm"``).

    Raises:
        InvalidParameterError: more than half the available memory (the message gives both).
    """
    nv = int(model.nv)
    check_allocation(
        2.0 * DATA_BYTES_PER_DOF_CUBED * float(nv) ** 3,
        f"{what} ({nv} rigid joints)",
        "Remedy: fewer segments (Pinocchio's data grows as the cube of the joints, four per "
        "segment)",
    )


class PeriodStatus:
    """Status codes of the compiled core's period integrators (``advance_dp5``,
    ``advance_exprb43``), as the C++ side defines them."""

    OK = 0
    OUT_OF_RANGE = 1
    """A non-finite state, or |q| or |q̇| beyond the bounds."""
    NOT_POSITIVE_DEFINITE = 2
    """M(q) failed its Cholesky factorisation."""
    ABOVE_TOLERANCE = 3
    """exprb43's error estimate stayed above the tolerance at the largest substep count."""


@runtime_checkable
class DynamicsBackend(Protocol):
    """One evaluation of a model's dynamics (unchecked float arrays of shape (n,))."""

    name: str
    """``"compiled"`` or ``"numpy"``."""

    def mass_matrix_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M(q), shape (n, n), [kg·m²], and h(q, q̇), shape (n,), [N·m] (eq. (2))."""
        ...

    def forward(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, f_ext: np.ndarray | None = None
    ) -> np.ndarray:
        """q̈ [rad/s²] (eq. (3)); f_ext a tip force [N] on an arm alone, (2,) on a planar
        arm and (3,) on a spatial one, or None.

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        ...

    def forward_derivatives(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q̈ [rad/s²] and its Jacobians ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ = M⁻¹, each (n, n)
        (:mod:`softmpc.model.derivatives`).

        Raises:
            numpy.linalg.LinAlgError: M(q) is not positive definite.
        """
        ...


def _compiled_factory() -> Callable[[Any, CoordinateLayout], DynamicsBackend]:
    from softmpc.model.backends.compiled import CompiledBackend

    return CompiledBackend


def _numpy_factory() -> Callable[[Any, CoordinateLayout], DynamicsBackend]:
    from softmpc.model.backends.numpy_backend import NumpyBackend

    return NumpyBackend


BACKENDS: dict[str, Callable[[], Callable[[Any, CoordinateLayout], DynamicsBackend]]] = {
    "compiled": _compiled_factory,
    "numpy": _numpy_factory,
}
"""Backend name -> a function returning its class (imported on first use)."""

_status: tuple[bool, str] | None = None


def backend_status() -> tuple[bool, str]:
    """(whether the compiled core is available, why or why not), checked once.

    The first call that finds the core missing warns once (:class:`SoftMPCWarning`).
    """
    global _status
    if _status is None:
        try:
            from softmpc.model import _dynamics_core  # noqa: F401
        except ImportError as exc:
            _status = (
                False,
                f"the compiled core is not installed ({exc}); it is built by `pip install .` "
                "when a C++17 compiler is present",
            )
            warnings.warn(
                "softmpc runs on its NumPy backend (10-20x slower than the compiled core on "
                "the paper's scenarios; set OPENBLAS_NUM_THREADS=1): " + _status[1],
                SoftMPCWarning,
                stacklevel=3,
            )
        else:
            _status = (True, "the compiled core was built at install")
    return _status


def make_backend(name: str, model: Any, layout: CoordinateLayout) -> DynamicsBackend:
    """The backend ``name`` (``"auto"``, ``"compiled"`` or ``"numpy"``) for a Pinocchio model
    and its coordinate layout.

    ``"auto"`` is the compiled core when it is installed and evaluates the layout's
    segment kinds, else NumPy.

    Raises:
        InvalidParameterError: an unknown name, or ``"compiled"`` when the core is missing
            or lacks a segment kind of the layout.
    """
    lacking = layout.core_kinds
    if name == "auto":
        name = "compiled" if backend_status()[0] and lacking is None else "numpy"
    if name not in BACKENDS:
        raise InvalidParameterError(f"backend must be one of {['auto', *BACKENDS]}, got {name!r}")
    if name == "compiled" and not backend_status()[0]:
        raise InvalidParameterError(f"backend 'compiled' is not available: {backend_status()[1]}")
    if name == "compiled" and lacking is not None:
        raise InvalidParameterError(
            f"backend 'compiled' has no {lacking} segments in this version: use backend="
            f"'numpy' (or 'auto', which picks it), got backend={name!r} for {lacking} segments"
        )
    return BACKENDS[name]()(model, layout)
