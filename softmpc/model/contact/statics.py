"""A pressed arm at rest: the equilibrium with the contacts, and the plant linearised there.

At rest under held torques τ the arm's equation (2) with the contacts' Q of eq. (C4) is

    τ + Q(q, 0) − h(q, 0) = 0,      h(q, 0) = g(q) + K q                      (S1)

which is where V(q) − τᵀq + Σ_p U_p(q) is stationary (at rest Q is the gradient of the
contacts' potential U of eq. (C3), the gravity and elastic energy V has gradient h(q, 0)):
found by descending that energy (BFGS), then polished by Powell's hybrid method on (S1)
itself (:func:`scipy.optimize.root`), so a stiff contact does not throw Newton's
iteration off the start. Linearised about that
rest, ẋ = A (x − x_eq) with

    A = [[0, I], [M⁻¹ (∂Q/∂q − ∂h/∂q), M⁻¹ (∂Q/∂q̇ − D)]]                     (S2)

by central differences of q̈ = M⁻¹ (τ + Q − h); its eigenvalues are the pressed plant's
time scales (the contact's spring against the arm, its damping and the friction's), which
docs/contact.md compares with the integrators' steps.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize, root

from softmpc._validation import as_vector
from softmpc.errors import SolverError
from softmpc.model.contact.body import ArmContactModel, ArmContacts
from softmpc.model.contact.force import contact_potential
from softmpc.model.dynamics import CurvatureDynamics

__all__ = ["pressed_eigenvalues", "pressed_equilibrium"]

_STEP = 1e-7  # central-difference step of q [rad] and q̇ [rad/s]


def pressed_equilibrium(
    dynamics: CurvatureDynamics,
    contacts: ArmContactModel,
    tau: npt.ArrayLike,
    q0: npt.ArrayLike | None = None,
) -> tuple[np.ndarray, ArmContacts]:
    """The rest of eq. (S1) and the contacts there.

    Args:
        dynamics: the arm's dynamics.
        contacts: its contact model (the same arm).
        tau: the held generalized torques, shape (n,), [N·m].
        q0: where the search starts, shape (n,), [rad] (default: the straight arm).

    Returns:
        (q (n,) [rad], the contacts at (q, 0)).

    Raises:
        SolverError: the search did not converge (the message gives the residual).
    """
    n = dynamics.n
    torque = as_vector(tau, "tau", n)
    start = np.zeros(n) if q0 is None else as_vector(q0, "q0", n)
    zero = np.zeros(n)

    def residual(q: np.ndarray) -> np.ndarray:
        _, h = dynamics.mass_matrix_and_bias(q, zero)
        result: np.ndarray = torque + contacts.generalized_force(q, zero) - h
        return result

    stiffness = np.repeat([p.stiffness for p in contacts.environment], contacts.n_arcs)

    def energy(q: np.ndarray) -> float:
        parts = dynamics.energy(q, zero)
        state = contacts.contacts(q, zero)
        gaps = np.where(state.active, state.gap, 0.0)
        stored = float(contact_potential(gaps, stiffness).sum())
        return parts["gravity"] + parts["elastic"] - float(torque @ q) + stored

    descent = minimize(
        energy, start, jac=lambda q: -residual(q), method="BFGS", options={"gtol": 1e-10}
    )
    solution = root(residual, descent.x, method="hybr", options={"xtol": 1e-13})
    error = float(np.max(np.abs(residual(solution.x))))
    # judged by the residual: hybr also reports "no progress" from a start that already solves it
    if not np.isfinite(error) or error > 1e-10 * max(1.0, float(np.max(np.abs(torque)))):
        raise SolverError(
            f"the pressed equilibrium did not converge: {solution.message} (largest residual "
            f"{error:.3g} N·m at q = {solution.x.tolist()})"
        )
    return solution.x, contacts.contacts(solution.x, zero)


def pressed_eigenvalues(
    dynamics: CurvatureDynamics, contacts: ArmContactModel, tau: npt.ArrayLike, q: npt.ArrayLike
) -> np.ndarray:
    """Eigenvalues of A of eq. (S2) at rest at q [1/s], sorted by decreasing magnitude.

    Args:
        dynamics: the arm's dynamics.
        contacts: its contact model.
        tau: the held torques, shape (n,), [N·m].
        q: the rest (e.g. from :func:`pressed_equilibrium`), shape (n,), [rad].
    """
    n = dynamics.n
    torque, qv = as_vector(tau, "tau", n), as_vector(q, "q", n)

    def acceleration(x: np.ndarray) -> np.ndarray:
        force = contacts.generalized_force(x[:n], x[n:])
        return dynamics.backend.forward(x[:n], x[n:], torque + force, None)

    x0 = np.concatenate((qv, np.zeros(n)))
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    for j in range(2 * n):
        step = np.zeros(2 * n)
        step[j] = _STEP
        A[n:, j] = (acceleration(x0 + step) - acceleration(x0 - step)) / (2.0 * _STEP)
    eigenvalues = np.linalg.eigvals(A)
    result: np.ndarray = eigenvalues[np.argsort(-np.abs(eigenvalues))]
    return result
