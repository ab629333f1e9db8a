"""The mapping ξ = m(q) of eqs. (4)-(5), its Jacobian and J̇ q̇ against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from softmpc.errors import NonFiniteError, ShapeError
from softmpc.model.half_sinc import SERIES_THRESHOLD
from softmpc.model.mapping import CurvatureMapping


@pytest.fixture
def mapping(rng: np.random.Generator) -> CurvatureMapping:
    return CurvatureMapping(rng.uniform(0.03, 0.12, 3))


def test_joint_positions_are_eq4_with_corrected_last_entry(mapping: CurvatureMapping) -> None:
    q = np.array([0.4, -1.2, 2.0])
    xi = mapping.joint_positions(q).reshape(3, 4)
    L = mapping.lengths
    np.testing.assert_allclose(xi[:, 0], q / 2, rtol=1e-15)
    np.testing.assert_allclose(xi[:, 1], L * np.sin(q / 2) / q, rtol=1e-15)
    np.testing.assert_allclose(xi[:, 2], L * np.sin(q / 2) / q, rtol=1e-15)
    np.testing.assert_allclose(xi[:, 3], +q / 2, rtol=1e-15)  # +q/2, not eq. (4)'s -q/2
    straight = mapping.joint_positions(np.zeros(3)).reshape(3, 4)
    np.testing.assert_allclose(straight, np.column_stack([0 * L, L / 2, L / 2, 0 * L]), atol=0)


def _states(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    special = [0.0, 1e-9, -1e-4, SERIES_THRESHOLD, SERIES_THRESHOLD * (1 + 1e-9), -0.2501]
    states = [np.full(n, v) for v in special]
    states += list(rng.uniform(-2.5, 2.5, (6, n)))
    return states


def test_jacobian_matches_finite_differences(
    rng: np.random.Generator, mapping: CurvatureMapping
) -> None:
    h = 1e-6  # central differences: error ~ h² L/24 + eps L / h ~ 1e-11 m/rad
    for q in _states(rng, 3):
        J = mapping.jacobian(q)
        assert J.shape == (12, 3)
        fd = np.column_stack(
            [
                (mapping.joint_positions(q + h * e) - mapping.joint_positions(q - h * e)) / (2 * h)
                for e in np.eye(3)
            ]
        )
        np.testing.assert_allclose(J, fd, rtol=1e-8, atol=1e-10)
        # Block diagonal: segment k's four joints depend on q_k only.
        mask = np.kron(np.eye(3), np.ones((4, 1))) == 0
        np.testing.assert_array_equal(J[mask], 0.0)
        np.testing.assert_allclose(mapping.jacobian_entries(q), J.sum(axis=1), rtol=0, atol=0)


def test_velocity_product_is_time_derivative_of_j_dq(
    rng: np.random.Generator, mapping: CurvatureMapping
) -> None:
    """J̇ q̇ = d/dt (J(q + t q̇) q̇) at t = 0, by central differences in t."""
    h = 1e-6
    for q in _states(rng, 3):
        dq = rng.uniform(-3.0, 3.0, 3)
        fd = (mapping.jacobian(q + h * dq) @ dq - mapping.jacobian(q - h * dq) @ dq) / (2 * h)
        np.testing.assert_allclose(mapping.velocity_product(q, dq), fd, rtol=1e-7, atol=1e-9)
        # It is also the second derivative of ξ along the line q + t q̇.
        xi = mapping.joint_positions
        fd2 = (xi(q + 1e-4 * dq) - 2 * xi(q) + xi(q - 1e-4 * dq)) / 1e-8
        np.testing.assert_allclose(mapping.velocity_product(q, dq), fd2, rtol=1e-5, atol=1e-8)


def test_velocity_product_at_zero_is_exact() -> None:
    """At q = 0, L s''(0) q̇² = -L q̇² / 24 on both prismatic rows."""
    m = CurvatureMapping([0.1])
    np.testing.assert_allclose(
        m.velocity_product([0.0], [2.0]), [0.0, -0.1 * 4 / 24, -0.1 * 4 / 24, 0.0], rtol=1e-15
    )


def test_all_terms_agree_with_the_separate_functions(
    rng: np.random.Generator, mapping: CurvatureMapping
) -> None:
    q, dq = rng.uniform(-2.0, 2.0, (2, 3))
    xi, dxi, acc, jac = mapping.all_terms(q, dq)
    np.testing.assert_allclose(xi, mapping.joint_positions(q), rtol=0, atol=0)
    np.testing.assert_allclose(dxi, mapping.jacobian(q) @ dq, rtol=1e-15)
    np.testing.assert_allclose(acc, mapping.velocity_product(q, dq), rtol=0, atol=0)
    np.testing.assert_allclose(jac, mapping.jacobian_entries(q), rtol=0, atol=0)


def test_mapping_rejects_bad_input(mapping: CurvatureMapping) -> None:
    with pytest.raises(ShapeError, match=r"q must have shape \(3,\), got \(2,\)"):
        mapping.joint_positions([0.1, 0.2])
    with pytest.raises(ShapeError, match=r"dq must have shape \(3,\), got \(4,\)"):
        mapping.velocity_product([0.1, 0.2, 0.3], [0.0] * 4)
    with pytest.raises(NonFiniteError, match="q must be finite"):
        mapping.jacobian([0.1, math.nan, 0.3])
