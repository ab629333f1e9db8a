"""The mapping from curvature space to the RPPR joint space, eqs. (4)-(5).

Each segment's bending angle q_i maps to four rigid joint coordinates (docs/paper-notes.md, items 2
and 3; both revolute joints carry +q_i/2, correcting the printed eq. (4)):

    m_i(q_i) = [q_i/2,  L_i s(q_i),  L_i s(q_i),  q_i/2],   s(q) = sin(q/2)/q,

stacked over the segments as in eq. (5). The mapping is separable, so its Jacobian J(q) is
block diagonal with one 4x1 column per segment, and the velocity-product term of
ξ̈ = J q̈ + J̇ q̇ is [0, L s'' q̇², L s'' q̇², 0] per segment.

This is the mapping of the planar PCC segment kind (:data:`softmpc.model.segments.PLANAR_PCC`):
:meth:`CurvatureMapping.dense_terms` and :meth:`CurvatureMapping.second_order_terms` are
what the coordinate layout (:mod:`softmpc.model.layout`) asks of every kind's mapping.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector, positive_vector
from softmpc.model.half_sinc import half_sinc, half_sinc_third

__all__ = ["JOINTS_PER_SEGMENT", "CurvatureMapping"]

JOINTS_PER_SEGMENT = 4
"""Rigid joints per segment in the RPPR chain (Table I)."""


class CurvatureMapping:
    """ξ = m(q), its Jacobian and J̇ q̇ for an arm with the given segment lengths.

    Args:
        lengths: segment arc lengths, shape (n,), [m].
    """

    def __init__(self, lengths: npt.ArrayLike) -> None:
        self.lengths = positive_vector(lengths, "lengths", unit="m")
        self.n = self.lengths.shape[0]
        self.nxi = JOINTS_PER_SEGMENT * self.n
        # Row and column of the one non-zero entry of J per rigid joint.
        self._rows = np.arange(self.nxi)
        self._cols = np.repeat(np.arange(self.n), JOINTS_PER_SEGMENT)

    def _check(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        return as_vector(q, name, self.n)

    def joint_positions(self, q: npt.ArrayLike) -> np.ndarray:
        """ξ = m(q), shape (4n,): [rad, m, m, rad] per segment (eqs. (4)-(5))."""
        qv = self._check(q)
        s, _, _ = half_sinc(qv)
        return self._stack(qv / 2.0, self.lengths * s)

    def jacobian_entries(self, q: npt.ArrayLike) -> np.ndarray:
        """The non-zero entries of J(q) = dm/dq, shape (4n,) (entry k sits at row k)."""
        qv = self._check(q)
        _, ds, _ = half_sinc(qv)
        return self._stack(np.full(self.n, 0.5), self.lengths * ds)

    def jacobian(self, q: npt.ArrayLike) -> np.ndarray:
        """J(q) = dm/dq, shape (4n, n), block diagonal."""
        return self._dense(self.jacobian_entries(q))

    def velocity_product(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray:
        """J̇(q, q̇) q̇, shape (4n,): the part of ξ̈ that does not depend on q̈."""
        qv = self._check(q)
        dqv = self._check(dq, "dq")
        _, _, d2s = half_sinc(qv)
        return self._stack(np.zeros(self.n), self.lengths * d2s * dqv**2)

    def all_terms(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """ξ, ξ̇ = J q̇, J̇ q̇ and the entries of J in one pass, for validated q, q̇.

        The dynamics call this once per evaluation; inputs are not re-validated here.
        """
        s, ds, d2s = half_sinc(q)
        xi = self._stack(q / 2.0, self.lengths * s)
        jac = self._stack(np.full(self.n, 0.5), self.lengths * ds)
        dxi = jac * np.repeat(dq, JOINTS_PER_SEGMENT)
        acc = self._stack(np.zeros(self.n), self.lengths * d2s * dq**2)
        return xi, dxi, acc, jac

    def derivative_terms(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The mapping's second-order terms for validated q, q̇, each shape (4n,).

        The entries of ∂J/∂q (entry k: J's entry k differentiated by its segment's q),
        [0, L s'', L s'', 0] per segment, and those of ∂(J̇ q̇)/∂q, [0, L s''' q̇², L s''' q̇², 0]
        per segment; both block diagonal like J, exact at q = 0 through the series.
        """
        _, _, d2s = half_sinc(q)
        d3s = half_sinc_third(q)
        zero = np.zeros(self.n)
        return self._stack(zero, self.lengths * d2s), self._stack(zero, self.lengths * d3s * dq**2)

    def dense_terms(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """ξ, ξ̇, J̇ q̇ (each (4n,)) and J as a matrix (4n, n), for validated q, q̇."""
        xi, dxi, acc, entries = self.all_terms(q, dq)
        return xi, dxi, acc, self._dense(entries)

    def second_order_terms(
        self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, r: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The mapping's second-order terms the derivatives need (docs/derivatives.md).

        Args:
            q: bending angles, shape (n,), [rad] (validated).
            dq: bending rates, shape (n,), [rad/s].
            ddq: bending accelerations, shape (n,), [rad/s²].
            r: a generalized force on ξ, shape (4n,) (the rigid chain's RNEA).

        Returns:
            (∂ξ̇/∂q, ∂ξ̈/∂q), each (4n, n), with ξ̇ = J q̇ and ξ̈ = J q̈ + J̇ q̇; and
            ∂(Jᵀ r)/∂q at fixed r, (n, n) (diagonal: j'_iᵀ r_i on segment i).
        """
        djac, dacc = self.derivative_terms(q, dq)
        dxi_dq = self._dense(djac * dq[self._cols])
        ddxi_dq = self._dense(djac * ddq[self._cols] + dacc)
        transpose = np.diag((djac * r).reshape(self.n, JOINTS_PER_SEGMENT).sum(axis=1))
        return dxi_dq, ddxi_dq, transpose

    def _dense(self, entries: np.ndarray) -> np.ndarray:
        """The block-diagonal (4n, n) matrix with ``entries`` (4n,) at J's places."""
        J = np.zeros((self.nxi, self.n))
        J[self._rows, self._cols] = entries
        return J

    def _stack(self, rev: np.ndarray, pri: np.ndarray) -> np.ndarray:
        out = np.empty((self.n, JOINTS_PER_SEGMENT))
        out[:, 0] = rev
        out[:, 1] = pri
        out[:, 2] = pri
        out[:, 3] = rev
        return out.reshape(-1)
