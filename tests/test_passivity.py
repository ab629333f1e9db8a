"""The plant is passive: with no input its mechanical energy never grows.

E = ½ q̇ᵀ M q̇ + V_gravity + ½ qᵀ K q (dyn.energy(q, dq)["total"]) obeys, along eq. (2),

    dE/dt = −q̇ᵀ D q̇ + q̇ᵀ τ

(Ṁ − 2C is skew, so the Coriolis terms do no work). With τ = 0, E is non-increasing, and
constant when D = 0. With τ held over a control period (zero-order hold) the input's work
over the period is exactly τ_kᵀ (q_{k+1} − q_k), which makes the balance checkable sample
by sample. Every run here goes through :func:`softmpc.simulate` at its default physics step.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.integrate import simpson

from softmpc import PAPER_ARM, CurvatureDynamics, Segment, SimulationResult, SoftArm, simulate

# Energy round-off: the terms of E are at most ~0.05 J for these arms and each is a few
# dozen float64 operations, so evaluating E errs by ~1e-17-1e-16 J, i.e. <= ~1e-15 of E0.
# 1e-12 relative leaves a 1000x margin over that and is ~1e9 times smaller than the
# energy the damping removes in these runs (checked below), so a single sample where E
# grew by more than round-off fails the test. (Measured on the paper's arm from
# q0 = (0.6, -0.4): the largest step-to-step change of E is -1.1e-15 J: E falls at every
# sample, even once the arm is at rest.)
ROUND_OFF = 1e-12


class HeldInput:
    """A controller that ignores the state: τ(t_k) from a function of time (zeros by default)."""

    def __init__(
        self, n: int, torque: Callable[[float], np.ndarray] | None = None, dt: float = 1e-3
    ):
        self.n = n
        self.torque = torque
        self.dt = dt

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.zeros(self.n) if self.torque is None else self.torque(t)

    def reset(self) -> None:
        """Stateless."""


def _hold_reference(n: int) -> Callable[[float], np.ndarray]:
    return lambda t: np.zeros(n)


def _energies(dyn: CurvatureDynamics, result: SimulationResult) -> np.ndarray:
    return np.array([dyn.energy(q, dq)["total"] for q, dq in zip(result.q, result.dq, strict=True)])


def _undamped(arm: SoftArm) -> SoftArm:
    segments = tuple(
        Segment(s.length, s.mass, s.stiffness, 0.0, s.inertia, s.radius) for s in arm.segments
    )
    return SoftArm(segments=segments, gravity=arm.gravity)


def _three_segments(rng: np.random.Generator) -> SoftArm:
    segments = tuple(
        Segment(
            length=float(rng.uniform(0.03, 0.10)),
            mass=float(rng.uniform(0.005, 0.05)),
            stiffness=float(rng.uniform(0.02, 0.1)),
            damping=float(rng.uniform(0.001, 0.005)),
        )
        for _ in range(3)
    )
    return SoftArm(segments=segments)


def _torque(t: float) -> np.ndarray:
    """A smooth input for the power-balance checks [N·m] (held per period by the loop)."""
    return np.array([0.02 * math.sin(2 * math.pi * 3 * t), -0.015 * math.cos(2 * math.pi * 5 * t)])


@pytest.mark.parametrize("case", ["paper arm at rest", "three segments moving"])
def test_energy_never_increases_without_input(rng: np.random.Generator, case: str) -> None:
    if case == "paper arm at rest":
        arm, q0, dq0 = PAPER_ARM, np.array([0.6, -0.4]), np.zeros(2)
    else:
        arm = _three_segments(rng)
        q0, dq0 = rng.uniform(-1.0, 1.0, 3), rng.uniform(-5.0, 5.0, 3)
    dyn = CurvatureDynamics(arm)
    n = arm.n_segments
    result = simulate(dyn, HeldInput(n), _hold_reference(n), t_final=0.3, q0=q0, dq0=dq0)
    energy = _energies(dyn, result)
    increase = np.diff(energy)
    assert increase.max() <= ROUND_OFF * energy[0], (increase.max(), int(increase.argmax()))
    # The tolerance is tiny next to what the damping dissipates: the check has teeth.
    assert energy[0] - energy[-1] > 1e9 * ROUND_OFF * energy[0]


def test_energy_constant_without_damping() -> None:
    """D = 0, τ = 0: E is conserved to 1e-6 relative over 1 s with the default integrator.

    (The arm swings at up to ~240 rad/s, so the check is not made on a quiet trajectory.)
    """
    arm = _undamped(PAPER_ARM)
    dyn = CurvatureDynamics(arm)
    result = simulate(dyn, HeldInput(2), _hold_reference(2), t_final=1.0, q0=(0.6, -0.4))
    assert result.physics_dt is not None
    energy = _energies(dyn, result)
    np.testing.assert_allclose(energy, energy[0], rtol=1e-6, atol=0.0)
    assert np.abs(result.dq).max() > 10.0  # it really moves
    kinetic = [dyn.energy(q, dq)["kinetic"] for q, dq in zip(result.q, result.dq, strict=True)]
    assert max(kinetic) > 0.1 * energy[0]  # and trades potential for kinetic energy


@pytest.mark.parametrize(("integrator", "bound"), [("dp5", 1e-9), ("exprb43", 1e-8)])
def test_power_balance_input_work_without_damping(integrator: str, bound: float) -> None:
    """D = 0: E(t_{k+1}) − E(t_k) = τ_kᵀ (q_{k+1} − q_k), the held input's exact work.

    The residual per period is the integrator's error: DP5 at its default step (bound
    1e-9 · E0, ~5e-11 J) and exprb43 at its default error tolerance of 1e-8 rad per
    substep (bound 1e-8 · E0); both far below the work itself (up to 2.5e-3 J per period).
    """
    arm = _undamped(PAPER_ARM)
    dyn = CurvatureDynamics(arm)
    result = simulate(
        dyn,
        HeldInput(2, _torque),
        _hold_reference(2),
        t_final=0.3,
        q0=(0.6, -0.4),
        integrator=integrator,
    )
    energy = _energies(dyn, result)
    work = np.einsum("ki,ki->k", result.tau[:-1], np.diff(result.q, axis=0))
    assert np.abs(work).max() > 1e-3
    np.testing.assert_allclose(np.diff(energy), work, rtol=0.0, atol=bound * energy[0])


def test_power_balance_with_damping() -> None:
    """dE/dt = −q̇ᵀ D q̇ + q̇ᵀ τ on the damped paper arm, window by window.

    The input changes every 1 ms and the run is sampled every 0.1 ms (control_dt, one DP5
    step each); over each 1 ms window the input's work is exactly τᵀΔq and the dissipated
    energy is ∫ q̇ᵀ D q̇ dt by Simpson's rule on the 11 samples. Simpson's error
    dominates: largest in the first window, where the bent arm is released and its fast
    mode (~0.13 ms) is barely resolved, 7e-4 of the window's |work| + dissipation
    (it falls 12x when the sampling is halved, as h⁴ should); median 5e-6. Bounds: 2e-3
    per window and 1e-4 of the total dissipation over the run (measured 7e-6).
    """
    dyn = CurvatureDynamics(PAPER_ARM)
    control_dt, hold = 1e-4, 1e-3
    per_window = round(hold / control_dt)

    def torque(t: float) -> np.ndarray:
        return _torque(math.floor(t / hold + 1e-9) * hold)

    result = simulate(
        dyn,
        HeldInput(2, torque, dt=control_dt),
        _hold_reference(2),
        t_final=0.2,
        control_dt=control_dt,
        q0=(0.6, -0.4),
    )
    energy = _energies(dyn, result)
    power = np.einsum("ki,i,ki->k", result.dq, PAPER_ARM.damping, result.dq)
    edges = np.arange(0, result.t.shape[0], per_window)
    starts, ends = edges[:-1], edges[1:]
    work = np.array(
        [result.tau[a] @ (result.q[b] - result.q[a]) for a, b in zip(starts, ends, strict=True)]
    )
    dissipated = np.array(
        [simpson(power[a : b + 1], dx=control_dt) for a, b in zip(starts, ends, strict=True)]
    )
    change = energy[ends] - energy[starts]
    residual = change - (work - dissipated)
    scale = np.abs(work) + dissipated
    assert np.all(np.abs(residual) <= 2e-3 * scale), np.max(np.abs(residual) / scale)
    assert abs(residual.sum()) <= 1e-4 * dissipated.sum()
    # Both terms matter in this run: the input does work and the damping dissipates.
    assert np.abs(work).sum() > 0.05 * dissipated.sum()
    assert dissipated.sum() > 0.1 * energy[0]
