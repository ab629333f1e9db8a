"""Viscoelastic segments: Maxwell branches in parallel with each segment's spring.

A segment's :attr:`~softmpc.model.arm.Segment.viscoelastic` branches, each a spring k_j
[N·m/rad] in series with a dashpot k_j τ_j [N·m·s/rad], act on each bending coordinate c of
their segment beside the spring K and the damper D of eq. (2). With w_j the dashpot's
deflection [rad] (the branch's internal state), the spring's deflection is q_c − w_j and

    τ_j = −k_j (q_c − w_j)                      (V1: the branch's torque on q_c)
    ẇ_j = (q_c − w_j) / τ_j                     (V2: the dashpot carries the spring's torque)
    V_j = ½ k_j (q_c − w_j)²,  P_j = k_j (q_c − w_j)² / τ_j ≥ 0
                                                (V3: stored energy, dissipated power)

One branch is the standard linear solid (Zener): held at q_c = q0 from a relaxed rest at
0, its torque relaxes as −(K + k_1 e^(−t/τ_1)) q0; several branches are a Prony series.
The branches' states w follow the actuator's in the plant's state, x = (q, q̇, z_a, w)
(:class:`~softmpc.model.plant.Plant`); a branch starts relaxed, w = q_c. An arm without
branches has no such states and its plant is exactly the elastic one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from softmpc.model.arm import SoftArm

__all__ = ["BranchJacobians", "Viscoelasticity"]


class BranchJacobians(NamedTuple):
    """The branches' part of the plant's Jacobians (soft coordinates only)."""

    dtau_dq: np.ndarray
    """∂τ/∂q, (n, n): −Σ k_j on each branch's coordinate."""
    dtau_dw: np.ndarray
    """∂τ/∂w, (n, m)."""
    dw_dq: np.ndarray
    """∂ẇ/∂q, (m, n)."""
    dw_dw: np.ndarray
    """∂ẇ/∂w, (m, m): −1/τ_j on the diagonal."""


class Viscoelasticity:
    """The Maxwell branches of an arm's segments, as the plant evaluates them.

    Args:
        coordinates: for each branch the soft coordinate it acts on (index into the arm's
            q), shape (m,).
        stiffness: k_j [N·m/rad], shape (m,).
        time_constant: τ_j [s], shape (m,).
        n: the number of the arm's coordinates.

    Attributes:
        n_states: m, the number of branches (one state w_j each).
        labels: one name per branch, ``w<segment>`` or ``w<segment>_<branch>`` (1-based).
    """

    def __init__(
        self,
        coordinates: np.ndarray,
        stiffness: np.ndarray,
        time_constant: np.ndarray,
        n: int,
        labels: list[str],
    ) -> None:
        self.coordinates = np.asarray(coordinates, dtype=np.intp)
        self.stiffness = np.asarray(stiffness, dtype=float)
        self.time_constant = np.asarray(time_constant, dtype=float)
        self.n = int(n)
        self.n_states = int(self.coordinates.shape[0])
        self.labels = labels
        self._select = np.zeros((self.n_states, self.n))
        self._select[np.arange(self.n_states), self.coordinates] = 1.0
        self._rate = 1.0 / self.time_constant

    @classmethod
    def of(cls, arm: SoftArm, coordinates_per_segment: int = 1) -> Viscoelasticity | None:
        """The branches of ``arm`` (None when no segment has any).

        Args:
            arm: the arm.
            coordinates_per_segment: entries of q per segment (its segment kind's); each
                branch acts on every one of its segment's bending coordinates.
        """
        if not arm.is_viscoelastic:
            return None
        coords, k, tau, labels = [], [], [], []
        per = coordinates_per_segment
        for i, seg in enumerate(arm.segments):
            several = len(seg.viscoelastic) > 1
            for j, (stiffness, time_constant) in enumerate(seg.viscoelastic):
                for c in range(per):
                    coords.append(i * per + c)
                    k.append(stiffness)
                    tau.append(time_constant)
                    name = f"w{i + 1}" + (f"_{j + 1}" if several else "")
                    labels.append(name + (f"_{c + 1}" if per > 1 else ""))
        return cls(np.array(coords), np.array(k), np.array(tau), arm.n_segments * per, labels)

    def initial_state(self, q: np.ndarray) -> np.ndarray:
        """w relaxed at the coordinates q: w_j = q_c, shape (m,)."""
        return np.asarray(q, dtype=float)[self.coordinates].copy()

    def spring_deflection(self, q: np.ndarray, w: np.ndarray) -> np.ndarray:
        """q_c − w_j, shape (m,) [rad]."""
        return q[self.coordinates] - w

    def torque(self, q: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Σ_j τ_j on each coordinate (eq. (V1)), shape (n,) [N·m]."""
        return -(self._select.T @ (self.stiffness * self.spring_deflection(q, w)))

    def state_derivative(self, q: np.ndarray, w: np.ndarray) -> np.ndarray:
        """ẇ (eq. (V2)), shape (m,) [rad/s]."""
        return self.spring_deflection(q, w) * self._rate

    def jacobians(self) -> BranchJacobians:
        """The branches' Jacobians (constant: eqs. (V1)-(V2) are linear)."""
        S, k = self._select, self.stiffness
        return BranchJacobians(
            dtau_dq=-(S.T * k) @ S,
            dtau_dw=S.T * k,
            dw_dq=S * self._rate[:, None],
            dw_dw=np.diag(-self._rate),
        )

    def energy(self, q: np.ndarray, w: np.ndarray) -> float:
        """Σ_j V_j, the energy the branches store (eq. (V3)) [J]."""
        d = self.spring_deflection(q, w)
        return float(0.5 * np.sum(self.stiffness * d * d))

    def dissipation(self, q: np.ndarray, w: np.ndarray) -> float:
        """Σ_j P_j, the power the dashpots dissipate (eq. (V3)) [W], ≥ 0."""
        d = self.spring_deflection(q, w)
        return float(np.sum(self.stiffness * d * d * self._rate))

    def core_parameters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(coordinates, stiffness, time_constant) as ``_dynamics_core.Viscoelastic`` takes
        them."""
        return self.coordinates.astype(np.int32), self.stiffness, self.time_constant
