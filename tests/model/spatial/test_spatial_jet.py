"""Jets (truncated Taylor arithmetic) and the half-angle functions of a bending vector."""

from __future__ import annotations

import math
from collections.abc import Callable

import mpmath
import numpy as np
import pytest

from softmpc.model.half_sinc import SERIES_THRESHOLD
from softmpc.model.spatial.half_angle import (
    SQUARE_SERIES_THRESHOLD,
    half_cosine,
    half_sinc_of_square,
    kappa,
    sigma,
    squared_bending,
)
from softmpc.model.spatial.jet import Jet, arcsin, arctan2, stack

# ---- jets --------------------------------------------------------------------------------


def _sin(u: Jet) -> Jet:
    v = u.value
    return u.compose(np.sin(v), np.cos(v), -np.sin(v), -np.cos(v))


FUNCTIONS: dict[str, Callable[[Jet, Jet, Jet], Jet]] = {
    "product": lambda a, b, c: a * b * c,
    "polynomial": lambda a, b, c: 3.0 * a * a * a * b - c * 2.0 + 1.5,
    "sin": lambda a, b, c: _sin(a * b + c),
    "atan2": lambda a, b, c: arctan2(a * b + c, 1.0 - a * a),
    "atan2 beyond π/2": lambda a, b, c: arctan2(a + 0.1 * b, -2.0 + 0.0 * c),
    "asin": lambda a, b, c: arcsin(0.5 * (a * b + c)),
    "difference": lambda a, b, c: 1.0 - (a - b) * (c - 2.0),
}


def _derivatives_by_differences(fn: Callable[[Jet, Jet, Jet], Jet], x: np.ndarray) -> list:
    """Gradient, Hessian and third derivative from central differences of lower orders."""
    h = 1e-5
    grads, hessians, thirds = [], [], []
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        up, down = fn(*Jet.variables(x + step, 3)), fn(*Jet.variables(x - step, 3))
        grads.append((up.value - down.value) / (2 * h))
        hessians.append((up.grad - down.grad) / (2 * h))
        thirds.append((up.hess - down.hess) / (2 * h))
    return [np.stack(grads, -1), np.stack(hessians, -1), np.stack(thirds, -1)]


@pytest.mark.parametrize("name", FUNCTIONS)
def test_jet_derivatives_equal_central_differences(rng: np.random.Generator, name: str) -> None:
    fn = FUNCTIONS[name]
    x = rng.uniform(-0.8, 0.8, (4, 3))  # four independent points at once (vectorised)
    jet = fn(*Jet.variables(x, 3))
    grad, hess, third = _derivatives_by_differences(fn, x)
    scale = 1.0 + np.abs(jet.value).max()
    np.testing.assert_allclose(jet.grad, grad, rtol=1e-8, atol=1e-8 * scale)
    np.testing.assert_allclose(jet.hess, hess, rtol=1e-7, atol=1e-7 * scale)
    np.testing.assert_allclose(jet.third, third, rtol=1e-6, atol=1e-6 * scale)
    # The derivatives are symmetric in their indices.
    np.testing.assert_allclose(jet.hess, jet.hess.swapaxes(-1, -2), rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(jet.third, jet.third.swapaxes(-1, -3), rtol=0, atol=1e-12 * scale)


def test_jet_orders_carry_only_what_they_hold() -> None:
    x = np.array([[0.3, -0.2, 0.1]])
    for order in (1, 2, 3):
        a, b, _ = Jet.variables(x, order)
        jet = arctan2(a * b, 1.0 - a)
        assert jet.order == order
        assert (jet.hess is None) == (order < 2)
        assert (jet.third is None) == (order < 3)
        full = arctan2(*(lambda p, r, _: (p * r, 1.0 - p))(*Jet.variables(x, 3)))
        np.testing.assert_allclose(jet.grad, full.grad, rtol=0, atol=0)


def test_arctan2_is_continuous_in_its_derivatives_across_the_branch_cut() -> None:
    """At x < 0 the value jumps by 2π across y = 0; the derivatives do not."""
    below = arctan2(*Jet.variables(np.array([[-1e-9, -1.0]]), 3)[:2])
    above = arctan2(*Jet.variables(np.array([[1e-9, -1.0]]), 3)[:2])
    np.testing.assert_allclose(above.value - below.value, 2 * math.pi, rtol=0, atol=3e-9)
    np.testing.assert_allclose(above.grad, below.grad, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(above.hess, below.hess, rtol=1e-8, atol=1e-8)


def test_stack_puts_the_new_axis_last_of_the_value_shape() -> None:
    a, b = Jet.variables(np.array([[1.0, 2.0], [3.0, 4.0]]), 2)
    stacked = stack([a, b, a * b])
    assert stacked.value.shape == (2, 3)
    assert stacked.grad.shape == (2, 3, 2)
    np.testing.assert_allclose(stacked.value, [[1.0, 2.0, 2.0], [3.0, 4.0, 12.0]])
    np.testing.assert_allclose(stacked.grad[1, 2], [4.0, 3.0])


# ---- the half-angle functions ----------------------------------------------------------

ANGLES = [
    0.0,
    1e-12,
    1e-8,
    1e-4,
    0.1,
    SERIES_THRESHOLD,
    0.5,
    SQUARE_SERIES_THRESHOLD * (1 - 1e-9),
    SQUARE_SERIES_THRESHOLD,
    SQUARE_SERIES_THRESHOLD * (1 + 1e-9),
    1.5,
    2.0,
    3.0,
    5.0,
    6.2,
]
"""θ [rad] at and near 0, on both sides of the switch, and up to nearly 2π."""

SIGMA_RTOL = (8e-15, 2e-15, 3e-14, 2e-11)
"""Relative tolerances of σ, σ_w, σ_ww, σ_www: ~3x the worst error measured against 60-digit
mpmath (at the switch, σ_www's closed form loses ~8e-12 of itself, its series ~8e-13; near
2π, σ = sin(θ/2)/θ itself is small and has ~3e-15)."""


def sigma_exact(w: float, k: int) -> mpmath.mpf:
    """d^kσ/dw^k at w from σ's power series Σ_j (−w)^j / (2^(2j+1) (2j+1)!), 60 digits."""
    with mpmath.workdps(60):
        terms = [
            mpmath.mpf(-1) ** j / (mpmath.mpf(2) ** (2 * j + 1) * mpmath.factorial(2 * j + 1))
            for j in range(60)
        ]
        return sum(
            (c * mpmath.ff(j, k) * mpmath.mpf(w) ** (j - k) for j, c in enumerate(terms) if j >= k),
            mpmath.mpf(0),
        )


@pytest.mark.parametrize("theta", ANGLES)
def test_half_sinc_of_square_matches_mpmath(theta: float) -> None:
    w = theta * theta
    values = half_sinc_of_square(w)
    for k, (value, rtol) in enumerate(zip(values, SIGMA_RTOL, strict=True)):
        exact = float(sigma_exact(w, k))
        np.testing.assert_allclose(value, exact, rtol=rtol, err_msg=f"derivative {k}")


def test_half_sinc_of_square_is_vectorised_across_the_switch() -> None:
    w = np.array(ANGLES) ** 2
    together = np.array(half_sinc_of_square(w))
    alone = np.array([half_sinc_of_square(v) for v in w]).T
    np.testing.assert_allclose(together, alone, rtol=1e-15, atol=0)


def test_half_angle_jets_are_the_closed_forms(rng: np.random.Generator) -> None:
    """σ, κ, cos(θ/2) as jets in b equal sin(θ/2)/θ, (1 − cos(θ/2))/θ², cos(θ/2)."""
    rows = np.column_stack((rng.uniform(-2.0, 2.0, (5, 2)), np.zeros(5)))
    w = squared_bending(rows, 3)
    theta = np.hypot(rows[:, 0], rows[:, 1])
    kap = kappa(w)
    np.testing.assert_allclose(w.value, theta**2, rtol=1e-15)
    np.testing.assert_allclose(sigma(w).value, np.sin(theta / 2) / theta, rtol=1e-14)
    np.testing.assert_allclose(kap.value, (1 - np.cos(theta / 2)) / theta**2, rtol=1e-13)
    np.testing.assert_allclose(half_cosine(w, kap).value, np.cos(theta / 2), rtol=1e-14)
    # ∇σ(|b|²) = 2 σ_w b and ∇²σ = 2 σ_w I + 4 σ_ww b bᵀ (on bx, by; nothing on e).
    _, s_w, s_ww, _ = half_sinc_of_square(theta**2)
    b = rows[:, :2]
    np.testing.assert_allclose(sigma(w).grad[:, :2], 2 * s_w[:, None] * b, rtol=1e-14)
    np.testing.assert_allclose(sigma(w).grad[:, 2], 0.0, atol=0)
    expected = 2 * s_w[:, None, None] * np.eye(2) + 4 * s_ww[:, None, None] * (
        b[:, :, None] * b[:, None, :]
    )
    np.testing.assert_allclose(sigma(w).hess[:, :2, :2], expected, rtol=1e-13, atol=1e-18)
