"""The contact force law: Hunt–Crossley normal force and regularised Coulomb friction.

At a contact with gap g [m] (negative when the bodies overlap), unit normal n (from the
other body towards this one) and velocity v [m/s] of this body's material point relative
to the other's, with penetration δ = max(0, −g), its rate δ̇ = −n·v and the slip
v_t = v − (n·v) n, the force on this body is (docs/contact.md)

    f_n = k δ^{3/2} max(0, 1 + d δ̇)                                    (C1)
    f_t = −μ f_n v_t / √(|v_t|² + v_s²)                                (C2)
    f   = f_n n + f_t

with k the stiffness [N/m^1.5], d the Hunt–Crossley damping [s/m], μ the friction
coefficient and v_s the slip velocity [m/s] of the regularisation. The elastic part is
the gradient of the potential

    U = (2/5) k δ^{5/2}                                                 (C3)

and the rest never adds energy: dU/dt − f·v = −k d δ^{3/2} δ̇² ≤ 0 while the bracket of
(C1) is positive, k δ^{3/2} δ̇ < 0 once it clips (separating fast), and f_t·v_t =
−μ f_n |v_t|² / √(|v_t|² + v_s²) ≤ 0. f is C¹ in g (it vanishes like δ^{3/2}) and smooth in
v except where the bracket of (C1) reaches 0.

The functions work on k contacts at once, one row each, with per-contact parameters.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "ContactForceJacobians",
    "contact_force_jacobians",
    "contact_forces",
    "contact_potential",
    "normal_stiffness",
]


def _parts(
    gap: np.ndarray,
    normal: np.ndarray,
    velocity: np.ndarray,
    stiffness: np.ndarray,
    damping: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """δ, δ̇, v_t, k δ^{3/2} and the clipped bracket of (C1)."""
    depth = np.maximum(-gap, 0.0)
    rate = -np.einsum("ij,ij->i", normal, velocity)
    slip = velocity + rate[:, None] * normal
    elastic = stiffness * depth * np.sqrt(depth)
    bracket = np.maximum(1.0 + damping * rate, 0.0)
    return depth, rate, slip, elastic, bracket


def contact_forces(
    gap: np.ndarray,
    normal: np.ndarray,
    velocity: np.ndarray,
    stiffness: np.ndarray,
    damping: np.ndarray,
    friction: np.ndarray,
    slip_velocity: np.ndarray,
) -> np.ndarray:
    """The force f of eqs. (C1)-(C2) on the body at each contact.

    Args:
        gap: g, shape (k,), [m] (a contact with g >= 0 carries no force).
        normal: n, unit, shape (k, 3).
        velocity: v, the relative velocity of the body's material point, (k, 3), [m/s].
        stiffness: k, shape (k,), [N/m^1.5].
        damping: d, shape (k,), [s/m].
        friction: μ, shape (k,).
        slip_velocity: v_s, shape (k,), [m/s], > 0.

    Returns:
        f, shape (k, 3), [N], in the frame of n and v (the world's).
    """
    _, _, slip, elastic, bracket = _parts(gap, normal, velocity, stiffness, damping)
    f_n = elastic * bracket
    speed = np.sqrt(np.einsum("ij,ij->i", slip, slip) + slip_velocity**2)
    result: np.ndarray = f_n[:, None] * normal - (friction * f_n / speed)[:, None] * slip
    return result


class ContactForceJacobians(NamedTuple):
    """f of :func:`contact_forces` and its partial derivatives, one block per contact."""

    force: np.ndarray
    """f, shape (k, 3), [N]."""
    d_gap: np.ndarray
    """∂f/∂g, shape (k, 3), [N/m]."""
    d_velocity: np.ndarray
    """∂f/∂v, shape (k, 3, 3), [N·s/m] (row: the force component)."""
    d_normal: np.ndarray
    """∂f/∂n with n taken as a free vector, shape (k, 3, 3), [N]."""


def contact_force_jacobians(
    gap: np.ndarray,
    normal: np.ndarray,
    velocity: np.ndarray,
    stiffness: np.ndarray,
    damping: np.ndarray,
    friction: np.ndarray,
    slip_velocity: np.ndarray,
) -> ContactForceJacobians:
    """f of eqs. (C1)-(C2) and its derivatives by g, v and n (arguments as :func:`contact_forces`).

    With e = k δ^{3/2}, c the bracket of (C1), s = √(|v_t|² + v_s²), w = v_t/s and
    W = ∂w/∂v_t = I/s − v_t v_tᵀ/s³:

        ∂f_n/∂g = −(3/2) k δ^{1/2} c,   ∂f_n/∂v = −e d [c > 0] nᵀ,   ∂f_n/∂n = −e d [c > 0] vᵀ
        ∂f/∂g = (n − μ w) ∂f_n/∂g
        ∂f/∂v = (n − μ w) ∂f_n/∂v − μ f_n W (I − n nᵀ)
        ∂f/∂n = f_n I + (n − μ w) ∂f_n/∂n + μ f_n W ((n·v) I + n vᵀ)

    Returns:
        The force and its Jacobians; at g >= 0 all are zero (f is C¹ at g = 0).
    """
    depth, _, slip, elastic, bracket = _parts(gap, normal, velocity, stiffness, damping)
    f_n = elastic * bracket
    k = gap.shape[0]
    speed = np.sqrt(np.einsum("ij,ij->i", slip, slip) + slip_velocity**2)
    w = slip / speed[:, None]
    eye = np.broadcast_to(np.eye(3), (k, 3, 3))
    W = eye / speed[:, None, None] - np.einsum("ki,kj->kij", slip, slip) / speed[:, None, None] ** 3
    direction = normal - friction[:, None] * w  # f = f_n (n − μ w)
    dfn_dgap = -1.5 * stiffness * np.sqrt(depth) * bracket
    damped = np.where(bracket > 0.0, elastic * damping, 0.0)
    dfn_dv = -damped[:, None] * normal
    dfn_dn = -damped[:, None] * velocity
    projector = eye - np.einsum("ki,kj->kij", normal, normal)
    mu_fn = (friction * f_n)[:, None, None]
    d_velocity = np.einsum("ki,kj->kij", direction, dfn_dv) - mu_fn * W @ projector
    n_dot_v = np.einsum("ij,ij->i", normal, velocity)
    dslip_dn = -(n_dot_v[:, None, None] * eye + np.einsum("ki,kj->kij", normal, velocity))
    d_normal = (
        f_n[:, None, None] * eye + np.einsum("ki,kj->kij", direction, dfn_dn) - mu_fn * W @ dslip_dn
    )
    force = f_n[:, None] * direction
    return ContactForceJacobians(force, direction * dfn_dgap[:, None], d_velocity, d_normal)


def contact_potential(gap: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """U = (2/5) k δ^{5/2} of eq. (C3), the elastic energy stored at each contact [J].

    Args:
        gap: g, shape (k,), [m].
        stiffness: k, shape (k,), [N/m^1.5].
    """
    depth = np.maximum(-gap, 0.0)
    result: np.ndarray = 0.4 * stiffness * depth**2 * np.sqrt(depth)
    return result


def normal_stiffness(force: float, stiffness: float) -> tuple[float, float]:
    """The penetration under a static normal force and the tangent stiffness there.

    Args:
        force: the normal force f_n [N], >= 0.
        stiffness: k [N/m^1.5].

    Returns:
        (δ = (f_n/k)^{2/3} [m], ∂f_n/∂δ = (3/2) f_n / δ [N/m]); (0, 0) at f_n = 0.
    """
    if force <= 0.0:
        return 0.0, 0.0
    depth = (force / stiffness) ** (2.0 / 3.0)
    return depth, 1.5 * force / depth
