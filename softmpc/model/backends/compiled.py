"""The compiled backend: the C++ core (``_dynamics_core.cpp``) behind the backend seam.

One C++ call evaluates the mapping, Pinocchio's C++ ``crba`` and ``rnea``, the pull-back
and the solve; the core also advances the plant over whole control periods (DP5 or exprb43
substeps), the ideal-torque plant or one driven by an actuator the core knows
(:func:`core_actuator`), which the integrators in :mod:`softmpc.sim.integrators` use as
their fast path. The C++ side rebuilds the rigid robot joint by joint from the Pinocchio
model it is given, so both backends evaluate the same robot.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from softmpc.model import _dynamics_core
from softmpc.model.arm import SoftArm
from softmpc.model.backends.base import PeriodStatus
from softmpc.model.half_sinc import SERIES_THRESHOLD, series_coefficients

__all__ = ["CompiledBackend", "core_actuator", "joint_specs"]

if (
    _dynamics_core.OK,
    _dynamics_core.OUT_OF_RANGE,
    _dynamics_core.NOT_POSITIVE_DEFINITE,
    _dynamics_core.ABOVE_TOLERANCE,
) != (
    PeriodStatus.OK,
    PeriodStatus.OUT_OF_RANGE,
    PeriodStatus.NOT_POSITIVE_DEFINITE,
    PeriodStatus.ABOVE_TOLERANCE,
):  # pragma: no cover - a build of the core out of step with this module
    raise ImportError("softmpc's compiled core is out of step with softmpc.model.backends")


def joint_specs(model: Any) -> list[tuple[Any, ...]]:
    """Each joint of the Pinocchio model as (type, axis, parent, R, p, mass, lever, inertia)."""
    joints = []
    for i in range(1, model.njoints):
        joint = model.joints[i].extract()
        placement, inertia = model.jointPlacements[i], model.inertias[i]
        joints.append(
            (
                model.joints[i].shortname(),
                np.asarray(getattr(joint, "axis", np.zeros(3)), dtype=float),
                int(model.parents[i]),
                placement.rotation,
                placement.translation,
                float(inertia.mass),
                inertia.lever,
                inertia.inertia,
            )
        )
    return joints


class CompiledBackend:
    """M, h and q̈ of an arm in one C++ call each.

    Args:
        model: the Pinocchio model of the arm's RPPR chain (4n joints).
        arm: the arm (lengths, stiffness K and damping D).

    Attributes:
        core: the C++ object; its period integrators are used by the integrators' fast
            paths.
    """

    name = "compiled"

    def __init__(self, model: Any, arm: SoftArm) -> None:
        s_series, ds_series, d2s_series = series_coefficients()
        self.core = _dynamics_core.DynamicsCore(
            joint_specs(model),
            np.asarray(model.gravity.linear, dtype=float),
            0,
            [0] * arm.n_segments,
            arm.lengths,
            arm.stiffness,
            arm.damping,
            s_series,
            ds_series,
            d2s_series,
            SERIES_THRESHOLD,
        )
        # A core built before forward_derivatives existed: its derivatives come from the
        # NumPy reference until the core is rebuilt (tests/test_derivatives.py requires it).
        self._reference: Any = None
        if not hasattr(self.core, "forward_derivatives"):
            from softmpc.model.backends.numpy_backend import NumpyBackend

            self._reference = NumpyBackend(model, arm)

    def mass_matrix_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M(q) [kg·m²] and h(q, q̇) [N·m] (eq. (2))."""
        M, h = self.core.mass_matrix_and_bias(q, dq)
        return M, h

    def forward(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, f_ext: np.ndarray | None = None
    ) -> np.ndarray:
        """q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h) [rad/s²] (eq. (3))."""
        try:
            return self.core.forward(q, dq, tau, f_ext)
        except ValueError as exc:  # the core's Cholesky failed
            raise np.linalg.LinAlgError(str(exc)) from exc

    def forward_derivatives(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q̈ [rad/s²] and ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ (:mod:`softmpc.model.derivatives`)."""
        if self._reference is not None:
            result: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] = (
                self._reference.forward_derivatives(q, dq, tau)
            )
            return result
        try:
            ddq, d_q, d_dq, d_tau = self.core.forward_derivatives(q, dq, tau)
        except ValueError as exc:  # the core's Cholesky failed
            raise np.linalg.LinAlgError(str(exc)) from exc
        return ddq, d_q, d_dq, d_tau


def core_actuator(kind: str, n: int, parameters: Sequence[np.ndarray]) -> Any:
    """The compiled core's actuator (``_dynamics_core.Actuator``) for the period integrators.

    Args:
        kind: ``"pressure_lag"``, ``"pressure_source"`` or ``"valve_chamber"``.
        n: number of segments.
        parameters: the actuator's parameter arrays, as its ``core_parameters()`` gives them.

    Raises:
        ValueError: an unknown kind, or arrays of the wrong number or size.
    """
    return _dynamics_core.Actuator(kind, n, [np.asarray(a, dtype=float) for a in parameters])
