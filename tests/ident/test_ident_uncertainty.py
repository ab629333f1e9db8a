"""softmpc.ident.uncertainty: a direction the data do not determine has an unbounded
variance (never zero), and an interval too wide to represent is unbounded, not an error."""

from __future__ import annotations

import math

import numpy as np

from softmpc.ident.uncertainty import Z95, covariance, interval


def test_covariance_of_a_full_rank_jacobian_is_the_inverse_normal_matrix(rng) -> None:
    J = rng.standard_normal((200, 4)) * np.array([1e-6, 1.0, 1e3, 10.0])
    cov, why = covariance(J)
    np.testing.assert_allclose(cov, np.linalg.inv(J.T @ J), rtol=1e-9)
    np.testing.assert_array_equal(why, 0)


def test_a_zero_column_is_undetermined_and_leaves_the_others_alone(rng) -> None:
    J = rng.standard_normal((100, 3))
    J[:, 1] = 0.0
    cov, why = covariance(J)
    assert why.tolist() == [0, 1, 0]
    assert cov[1, 1] == math.inf
    kept = J[:, [0, 2]]
    np.testing.assert_allclose(cov[np.ix_([0, 2], [0, 2])], np.linalg.inv(kept.T @ kept))


def test_dependent_columns_are_undetermined(rng) -> None:
    J = rng.standard_normal((100, 3))
    J[:, 2] = 2.0 * J[:, 0] - J[:, 1]
    cov, why = covariance(J)
    assert why.tolist() == [2, 2, 2]
    assert np.all(np.diag(cov) == math.inf)


def test_an_all_zero_jacobian_determines_nothing() -> None:
    cov, why = covariance(np.zeros((50, 2)))
    assert why.tolist() == [1, 1]
    assert np.all(np.diag(cov) == math.inf)


def test_intervals_of_log_and_plain_parameters() -> None:
    stderr, (lo, hi) = interval(2.0, 0.1, log=True)
    assert stderr == 2.0 * 0.1
    np.testing.assert_allclose((lo, hi), (2.0 * math.exp(-Z95 * 0.1), 2.0 * math.exp(Z95 * 0.1)))
    stderr, (lo, hi) = interval(0.01, 0.002, log=False)
    np.testing.assert_allclose((stderr, lo, hi), (0.002, 0.01 - Z95 * 0.002, 0.01 + Z95 * 0.002))


def test_an_interval_too_wide_to_represent_is_unbounded() -> None:
    stderr, (lo, hi) = interval(0.02, 1e3, log=True)  # exp(1960) overflows a float
    assert (lo, hi) == (0.0, math.inf)
    assert stderr == 20.0
    stderr, (lo, hi) = interval(0.02, math.inf, log=True)
    assert stderr == math.inf
    assert hi == math.inf
