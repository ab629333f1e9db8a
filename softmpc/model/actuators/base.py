"""The actuator seam: a command u in, a generalized torque τ out, an optional state z.

With the arm's state (q, q̇) and the actuator's own state z (e.g. chamber pressures [Pa]),
the plant is

    M(q) q̈ + h(q, q̇) = τ(q, z, u) + J_tipᵀ f_ext,    ż = f_z(q, q̇, z, u).

An actuator is written once for any number of segments: :meth:`Actuator.for_segments`
returns the actuator sized for an arm of n segments (parameters broadcast, checked), which
is what :class:`~softmpc.model.plant.Plant` holds.

An actuator whose commands have a range (a valve opening in [−1, 1]) may also define
``check_command(u)``, raising :class:`~softmpc.errors.ControllerError` for a command
outside it; the plant calls it once per control period (optional, not in the protocol).

An actuator the compiled core implements too may define ``core_parameters()``, returning
its kind and its parameter arrays as ``_dynamics_core.Actuator`` takes them (optional, not
in the protocol): :meth:`~softmpc.model.plant.Plant.compiled` then lets the integrators
advance the plant in the core. The Python methods stay the reference the core is tested
against (tests/test_actuated_core.py).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Actuator"]


@runtime_checkable
class Actuator(Protocol):
    """What the plant needs of an actuator (unchecked float arrays in its methods)."""

    @property
    def n_states(self) -> int:
        """Size of z (0 for an actuator without state)."""
        ...

    @property
    def n_inputs(self) -> int:
        """Size of the command u."""
        ...

    def for_segments(self, n: int) -> Actuator:
        """This actuator sized for an arm of ``n`` segments (raises on a size mismatch)."""
        ...

    def initial_state(self) -> np.ndarray:
        """z at rest, shape (n_states,) (e.g. atmospheric pressure: 0 Pa gauge)."""
        ...

    def state_derivative(
        self, q: np.ndarray, dq: np.ndarray, z: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """ż, shape (n_states,)."""
        ...

    def torque(self, q: np.ndarray, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """τ [N·m], shape (n,)."""
        ...
