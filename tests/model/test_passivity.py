"""The plant is passive: with no input its mechanical energy never grows.

E = ½ q̇ᵀ M q̇ + V_gravity + ½ qᵀ K q (dyn.energy(q, dq)["total"]) obeys, along eq. (2),

    dE/dt = −q̇ᵀ D q̇ + q̇ᵀ τ

(Ṁ − 2C is skew, so the Coriolis terms do no work). With τ = 0, E is non-increasing, and
constant when D = 0. With τ held over a control period (zero-order hold) the input's work
over the period is exactly τ_kᵀ (q_{k+1} − q_k), which makes the balance checkable sample
by sample. Every run here goes through :func:`softmpc.simulate` at its default physics step.

A closed pneumatic chamber (ValveChamber, u = 0) adds the energy its gas stores; the
balance, and when it makes the plant passive, is derived above those tests below.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.integrate import simpson

from softmpc import PAPER_ARM, CurvatureDynamics, Segment, SimulationResult, SoftArm, simulate
from softmpc.model.actuators import ValveChamber
from softmpc.model.plant import Plant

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


# --- a closed valve: the chamber's gas stores energy too ------------------------------------
#
# ValveChamber with u = 0 (valve closed): ṁ = 0, so ṗ = −n p V̇ / V, i.e. p V(q)ⁿ stays
# constant along the motion (a closed polytropic chamber, V(q) = V₀ + V_q q per segment),
# and the chamber pushes its segment with τ = g (p − p_atm).
#
# The gas does work on its walls at the rate p V̇ and the atmosphere outside takes back
# p_atm V̇, so what the gas gives the arm is (p − p_atm) V̇ = (p − p_atm) V_q q̇. Its stored
# energy, the work it can still do expanding along its polytrope until it is at the
# atmosphere (volume V_a = V (p/p_atm)^(1/n)), is the exergy
#
#     E_gas = ∫_V^{V_a} (p' − p_atm) dV' = (p V − p_atm V_a)/(n − 1) − p_atm (V_a − V),
#     E_gas = p V ln(p/p_atm) − (p − p_atm) V                          (n = 1),
#
# so that dE_gas/dt = −(p − p_atm) V̇ along the closed chamber's motion. With the arm's
# E_arm (kinetic, gravity, elastic: dE_arm/dt = −q̇ᵀ D q̇ + q̇ᵀ τ, see the top of this file):
#
#     d(E_arm + Σ E_gas)/dt = −q̇ᵀ D q̇ + Σᵢ (gᵢ − V_q,ᵢ) (pᵢ − p_atm) q̇ᵢ.
#
# The model does not tie the torque gain g to the volume slope V_q (two independent
# parameters; by default V_q = 0, a fixed volume): only with g = V_q is the torque the
# chamber's own work, and only then is the closed chamber + arm passive. With g ≠ V_q the
# last term is work from nowhere (or lost): the energy can grow, and the tests below
# measure that it follows that term. With V_q = 0 the chamber's pressure cannot change,
# τ is a constant torque, and E_arm − τᵀq (its potential) is what cannot grow.

ATMOSPHERE = 101325.0  # [Pa], ValveChamber's default


class FillThenClose:
    """Valves wide open (u = 1) until ``t_close``, then closed (u = 0) for good."""

    def __init__(self, n: int, t_close: float) -> None:
        self.n, self.t_close = n, t_close

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.ones(self.n) if t < self.t_close - 1e-12 else np.zeros(self.n)

    def reset(self) -> None:
        """Stateless."""


def gas_exergy(p: np.ndarray, volume: np.ndarray, n: float) -> np.ndarray:
    """E_gas [J] of closed chambers at absolute pressures p [Pa] and volumes V [m³]."""
    if n == 1.0:
        return p * volume * np.log(p / ATMOSPHERE) - (p - ATMOSPHERE) * volume
    v_atm = volume * (p / ATMOSPHERE) ** (1.0 / n)
    return (p * volume - ATMOSPHERE * v_atm) / (n - 1.0) - ATMOSPHERE * (v_atm - volume)


@pytest.mark.parametrize("n", [1.0, 1.2, 1.4])
def test_gas_exergy_is_the_work_left_to_the_atmosphere(n: float) -> None:
    """The closed form above against quadrature of ∫ (C V'^(−n) − p_atm) dV'."""
    from scipy.integrate import quad

    p, volume = 250e3, 8.3e-6
    constant = p * volume**n
    v_atm = (constant / ATMOSPHERE) ** (1.0 / n)
    work, _ = quad(lambda v: constant * v**-n - ATMOSPHERE, volume, v_atm, epsabs=0.0, epsrel=1e-13)
    np.testing.assert_allclose(gas_exergy(np.array(p), np.array(volume), n), work, rtol=1e-10)


T_CLOSE = 0.04  # [s] the valves fill the chambers (to ~240 kPa) and bend the arm, then close


def _closed_valve_run(
    arm: SoftArm, gain: float, volume_slope: float, n: float = 1.0, control_dt: float = 1e-3
) -> tuple[CurvatureDynamics, ValveChamber, SimulationResult, int]:
    """A run whose valves close at T_CLOSE, with the sample k at which they are closed."""
    dyn = CurvatureDynamics(arm)
    valve = ValveChamber(
        gain=gain, conductance=2e-9, volume=8e-6, volume_slope=volume_slope, polytropic_index=n
    ).for_segments(arm.n_segments)
    result = simulate(
        Plant(dyn, valve),
        FillThenClose(arm.n_segments, T_CLOSE),
        _hold_reference(arm.n_segments),
        t_final=0.5,
        control_dt=control_dt,
        q0=(0.3, -0.2),
    )
    assert result.z is not None
    return dyn, valve, result, round(T_CLOSE / control_dt)


def _total_energy(
    dyn: CurvatureDynamics, valve: ValveChamber, result: SimulationResult, n: float
) -> tuple[np.ndarray, np.ndarray]:
    """(E_arm + Σ E_gas, Σ E_gas) per sample [J]."""
    assert result.z is not None
    volume = np.array([valve.volume_at(q) for q in result.q])
    gas = gas_exergy(result.z + ATMOSPHERE, volume, n).sum(axis=1)
    return _energies(dyn, result) + gas, gas


@pytest.mark.parametrize("n", [1.0, 1.4])
def test_closed_valve_chamber_is_passive_when_its_torque_is_its_work(n: float) -> None:
    """g = V_q: E_arm + Σ E_gas never grows past round-off; it falls by ∫ q̇ᵀ D q̇ dt.

    From the moment the valves close the arm is bent (q ≈ (0.55, 1.03) rad for n = 1)
    and moving (q̇ ≈ 30-40 rad/s), the chambers at ~240 kPa. Measured (exprb43, the
    default; n = 1 / n = 1.4): the largest step-to-step rise of E is 9e-16 J / 5e-15 J
    against E = 3.1 J / 2.3 J, round-off; p Vⁿ stays constant to 2e-9; the gas's exergy
    swings by 0.76 J / 0.69 J, so the chamber really trades energy with the arm; E falls
    by 0.441 J / 0.430 J, which the damping's ∫ q̇ᵀ D q̇ dt (trapezoid on the 1 ms
    samples) matches to 5e-5.
    """
    dyn, valve, result, k = _closed_valve_run(PAPER_ARM, 1e-6, 1e-6, n)
    energy, gas = _total_energy(dyn, valve, result, n)
    energy, gas = energy[k:], gas[k:]
    assert result.z is not None
    # The closed chamber: p Vⁿ constant, to the integrator's tolerance.
    invariant = (result.z[k:] + ATMOSPHERE) * np.array(
        [valve.volume_at(q) for q in result.q[k:]]
    ) ** n
    np.testing.assert_allclose(invariant, np.broadcast_to(invariant[0], invariant.shape), rtol=1e-7)
    increase = np.diff(energy)
    assert increase.max() <= ROUND_OFF * energy[0], (increase.max(), int(increase.argmax()))
    power = np.einsum("ki,i,ki->k", result.dq[k:], PAPER_ARM.damping, result.dq[k:])
    dissipated = float(np.trapezoid(power, result.t[k:]))
    np.testing.assert_allclose(energy[0] - energy[-1], dissipated, rtol=1e-3)
    # Teeth: the drop is 1e9 times the tolerance, and the gas's share moves by far more
    # than the tolerance too (a wrong E_gas would show as a rise).
    assert energy[0] - energy[-1] > 1e9 * ROUND_OFF * energy[0]
    assert np.ptp(gas) > 0.1


def test_closed_valve_chamber_conserves_energy_without_damping() -> None:
    """g = V_q, D = 0: E_arm + Σ E_gas constant to 1e-7 of E (measured 2.4e-8, exprb43)."""
    dyn, valve, result, k = _closed_valve_run(_undamped(PAPER_ARM), 1e-6, 1e-6)
    energy, gas = _total_energy(dyn, valve, result, 1.0)
    np.testing.assert_allclose(energy[k:], energy[k], rtol=1e-7)
    arm_energy = _energies(dyn, result)[k:]
    assert np.ptp(arm_energy) > 0.1  # the arm and the gas trade 1.4 J back and forth
    assert np.ptp(gas[k:]) > 0.1


def test_closed_valve_chamber_with_gain_not_its_volume_slope_is_not_passive() -> None:
    """g = 2 V_q, D = 0: E changes by exactly the work ∫ Σ (g − V_q)(p − p_atm) q̇ dt.

    The model's own energy balance, with the mismatch: E rises by up to 0.011 J between
    two 0.1 ms samples (0.094 J over 1 ms) and swings by 0.93 J, where the consistent
    chamber (g = V_q) conserves it to 2e-8. Sampled every 0.1 ms, Simpson's rule
    integrates the mismatch's power to 3e-6 of its swing (bound 1e-4).
    """
    from scipy.integrate import cumulative_simpson

    gain, slope = 1e-6, 0.5e-6
    dyn, valve, result, k = _closed_valve_run(_undamped(PAPER_ARM), gain, slope, control_dt=1e-4)
    assert result.z is not None
    energy, _ = _total_energy(dyn, valve, result, 1.0)
    power = np.einsum("ki,ki->k", (gain - slope) * result.z[k:], result.dq[k:])
    work = cumulative_simpson(power, x=result.t[k:], initial=0.0)
    assert np.ptp(work) > 0.5  # energy from nowhere, then back: not passive
    assert np.diff(energy[k:]).max() > 1e6 * ROUND_OFF * energy[k]
    np.testing.assert_allclose(energy[k:] - energy[k], work, rtol=0.0, atol=1e-4 * np.ptp(work))


def test_closed_fixed_volume_chamber_holds_its_pressure() -> None:
    """V_q = 0 (the default): with u = 0 the pressure is constant, exactly (ṗ = 0).

    τ = g (p − p_atm) is then a constant torque, whose potential is −τᵀq: E_arm − τᵀq is
    what cannot grow. Measured: it falls at every sample (largest step −8e-12 J), by
    0.66 J in all, the damping's ∫ q̇ᵀ D q̇ dt.
    """
    dyn, _, result, k = _closed_valve_run(PAPER_ARM, 1e-6, 0.0)
    assert result.z is not None
    np.testing.assert_array_equal(result.z[k:], np.broadcast_to(result.z[k], result.z[k:].shape))
    tau = 1e-6 * result.z[k]
    np.testing.assert_allclose(result.tau[k:], np.broadcast_to(tau, result.tau[k:].shape), rtol=0)
    energy = _energies(dyn, result)[k:] - result.q[k:] @ tau
    increase = np.diff(energy)
    assert increase.max() <= ROUND_OFF * abs(energy[0]), increase.max()
    power = np.einsum("ki,i,ki->k", result.dq[k:], PAPER_ARM.damping, result.dq[k:])
    np.testing.assert_allclose(energy[0] - energy[-1], np.trapezoid(power, result.t[k:]), rtol=1e-3)
    assert energy[0] - energy[-1] > 0.1
