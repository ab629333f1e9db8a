"""How many periods of delay a controller's loop tolerates, measured on its linearisation.

In :func:`softmpc.simulate` the command computed from x(t_k) acts from t_k; a delay of d
periods the controller does not know about makes it act from t_{k+d}. On the loop
linearised about the reference's start pose at rest (an actuator's state where it rests
under the controller's command there), with the plant discretised exactly
for the held command (ẋ = A x + B u, [Φ Γ] from the matrix exponential) and the
controller's gain K = ∂u/∂x (central differences, the controller reset before each call:
its static part), the delay is a shift register:

    x_{k+1} = Φ x_k + Γ u_{k−d},   u_k = K x_k,

and the loop is stable when the spectral radius of that (2n + n_z + d n_u)-square matrix
is below 1. :func:`loop_tolerance` gives the radius for d = 0 … :data:`MAX_CHECKED` and
the largest d up to which every delay is stable (docs/hardware.md has the figures of the
registered controllers: the paper's MPC tolerates none); a controller without feedback (the
supervisor's fallback) tolerates every delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from softmpc._validation import positive
from softmpc.controllers.base import Controller, Reference, uses_actuator_state
from softmpc.model.plant import Plant

__all__ = ["MAX_CHECKED", "LoopTolerance", "loop_tolerance"]

MAX_CHECKED = 10
"""The longest delay checked [periods]."""

STATE_STEP = 1e-7
"""The central-difference step of the state [rad, rad/s, command units]."""


@dataclass(frozen=True)
class LoopTolerance:
    """The linearised loop's spectral radius per delay (module docstring).

    Attributes:
        radius: spectral radius with d = 0, 1, … :data:`MAX_CHECKED` periods of delay.
        delay: the largest d with every radius up to it below 1 (None: unstable even
            without delay).
    """

    radius: tuple[float, ...]

    @property
    def delay(self) -> int | None:
        """The largest tolerated delay [periods], or None (module docstring)."""
        tolerated = None
        for d, value in enumerate(self.radius):
            if not value < 1.0:
                break
            tolerated = d
        return tolerated

    def doubling_periods(self, delay: int) -> float:
        """Periods a perturbation takes to double under ``delay`` (inf when stable there)."""
        value = self.radius[min(delay, len(self.radius) - 1)]
        return math.inf if value <= 1.0 else math.log(2.0) / math.log(value)


def _gain(
    controller: Controller, reference: Reference, x: np.ndarray, n: int, t: float, za: int
) -> tuple[np.ndarray, np.ndarray]:
    """(u at x, ∂u/∂x) of the controller's static part at t (reset before each call); the
    controller sees the actuator's state z_a (``za`` entries), not a branch's."""
    with_z = uses_actuator_state(controller)

    def command(state: np.ndarray) -> np.ndarray:
        controller.reset()
        q, dq, z = state[:n], state[n : 2 * n], state[2 * n : 2 * n + za]
        out = controller(t, q, dq, reference, z=z) if with_z else controller(t, q, dq, reference)  # type: ignore[call-arg]
        return np.asarray(out, float)

    u0 = command(x)
    gain = np.empty((u0.shape[0], x.shape[0]))
    for j in range(x.shape[0]):
        dx = np.zeros_like(x)
        dx[j] = STATE_STEP * max(1.0, abs(float(x[j])))
        gain[:, j] = (command(x + dx) - command(x - dx)) / (2.0 * dx[j])
    controller.reset()
    return u0, gain


def _actuator_at_rest(plant: Plant, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """x with the actuator's state z where ż = 0 under u, q and q̇ held (Newton's method
    with a difference Jacobian); x itself when that does not converge."""
    n2 = 2 * plant.n
    state = x.copy()
    for _ in range(20):
        dz = plant.derivative(state, u)[n2:]
        if np.abs(dz).max() <= 1e-9 * max(1.0, float(np.abs(state[n2:]).max())):
            return state
        J = np.empty((dz.shape[0], dz.shape[0]))
        for j in range(dz.shape[0]):
            shifted = state.copy()
            step = STATE_STEP * max(1.0, abs(float(state[n2 + j])))
            shifted[n2 + j] += step
            J[:, j] = (plant.derivative(shifted, u)[n2:] - dz) / step
        try:
            state[n2:] = state[n2:] - np.linalg.solve(J, dz)
        except np.linalg.LinAlgError:
            return x
    return x


def _plant_matrices(plant: Plant, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) = (∂f/∂x, ∂f/∂u) of the plant at (x, u) by central differences."""
    d, m = x.shape[0], u.shape[0]
    A, B = np.empty((d, d)), np.empty((d, m))
    for j in range(d):
        dx = np.zeros(d)
        dx[j] = STATE_STEP * max(1.0, abs(float(x[j])))
        A[:, j] = (plant.derivative(x + dx, u) - plant.derivative(x - dx, u)) / (2.0 * dx[j])
    for j in range(m):
        du = np.zeros(m)
        du[j] = STATE_STEP * max(1.0, abs(float(u[j])))
        B[:, j] = (plant.derivative(x, u + du) - plant.derivative(x, u - du)) / (2.0 * du[j])
    return A, B


def loop_tolerance(
    controller: Controller, plant: Plant, dt: float, reference: Reference, t: float = 0.0
) -> LoopTolerance:
    """The spectral radius of the linearised loop per delay (module docstring).

    Args:
        controller: the controller (called as the runner calls it; reset afterwards).
        plant: its model.
        dt: the control period [s].
        reference: t -> q_d [rad]; the loop is linearised at rest at q_d(t).
        t: the time of the linearisation [s].
    """
    dt = positive(dt, "dt", "s")
    n = plant.n
    q_d = np.asarray(reference(t), float)
    x = plant.initial_state(q_d, np.zeros(n))
    u, K = _gain(controller, reference, x, n, t, plant.n_za)
    if plant.n_z:  # the actuator's state at rest under that command, and the gain there
        x = _actuator_at_rest(plant, x, u)
        u, K = _gain(controller, reference, x, n, t, plant.n_za)
    A, B = _plant_matrices(plant, x, u)
    d, m = A.shape[0], B.shape[1]
    block = np.zeros((d + m, d + m))
    block[:d, :d], block[:d, d:] = A, B
    discrete = expm(block * dt)
    Phi, Gamma = discrete[:d, :d], discrete[:d, d:]
    radius = []
    for delay in range(MAX_CHECKED + 1):
        size = d + delay * m
        loop = np.zeros((size, size))
        loop[:d, :d] = Phi
        if delay == 0:
            loop[:d, :d] += Gamma @ K
        else:
            loop[:d, size - m :] = Gamma  # the command written `delay` periods ago acts
            loop[d : d + m, :d] = K  # the newest command enters the register
            for j in range(1, delay):
                loop[d + j * m : d + (j + 1) * m, d + (j - 1) * m : d + j * m] = np.eye(m)
        radius.append(float(np.max(np.abs(np.linalg.eigvals(loop)))))
    return LoopTolerance(tuple(radius))
