"""The compiled core evaluating a HybridRobot: M, h and q̈ in one C++ call each.

The core (``_dynamics_core.cpp``) is rebuilt from the combined model joint by joint, as
for a soft arm alone, with ``rigid_joints`` telling it that the robot's joints come first
and map by the identity. It needs that order (the robot's joints at velocity indices
0..n_rigid-1, then the arms' segments one after the other), which
:func:`~softmpc.model.hybrid.compose.append_arms` produces; another order raises
ImportError so that the caller falls back to NumPy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softmpc.model import _dynamics_core
from softmpc.model.backends.compiled import joint_specs
from softmpc.model.half_sinc import SERIES_THRESHOLD, series_coefficients
from softmpc.model.hybrid.layout import CoordinateLayout
from softmpc.model.mapping import JOINTS_PER_SEGMENT

__all__ = ["CompiledHybrid"]


class CompiledHybrid:
    """The hybrid robot's dynamics on the compiled core.

    Args:
        model: the combined Pinocchio model.
        layout: its coordinate layout (rigid joints first, then the arms).
        damping: viscous damping per coordinate, shape (n,).

    Raises:
        ImportError: the core predates rigid joints, or the model's joints are not in the
            order the core needs.
    """

    name = "compiled"

    def __init__(self, model: Any, layout: CoordinateLayout, damping: np.ndarray) -> None:
        if not hasattr(_dynamics_core.DynamicsCore, "rigid_joints"):
            raise ImportError("the compiled core was built before it served rigid joints")
        expected = layout.n_rigid
        if not np.array_equal(layout.rigid_v, np.arange(layout.n_rigid)):
            raise ImportError("the rigid joints do not come first in the combined model")
        for block in layout.blocks:
            if block.v_start != expected:
                raise ImportError("the arms' chains do not follow the rigid joints in order")
            expected += JOINTS_PER_SEGMENT * block.n
        lengths = np.concatenate([b.arm.lengths for b in layout.blocks])
        s_series, ds_series, d2s_series = series_coefficients()
        self.core = _dynamics_core.DynamicsCore(
            joint_specs(model),
            np.asarray(model.gravity.linear, dtype=float),
            layout.n_rigid,
            [0] * len(lengths),
            lengths,
            np.asarray(layout.stiffness, dtype=float),
            np.asarray(damping, dtype=float),
            s_series,
            ds_series,
            d2s_series,
            SERIES_THRESHOLD,
        )

    def mass_matrix_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and h(q, q̇)."""
        M, h = self.core.mass_matrix_and_bias(q, dq)
        return M, h

    def forward(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M⁻¹ (τ − h)."""
        try:
            return self.core.forward(q, dq, tau, None)
        except ValueError as exc:  # the core's Cholesky failed
            raise np.linalg.LinAlgError(str(exc)) from exc

    def forward_derivatives(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q̈ and ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ (docs/derivatives.md; the identity map on rigid joints)."""
        try:
            ddq, d_q, d_dq, d_tau = self.core.forward_derivatives(q, dq, tau)
        except ValueError as exc:  # the core's Cholesky failed
            raise np.linalg.LinAlgError(str(exc)) from exc
        return ddq, d_q, d_dq, d_tau
