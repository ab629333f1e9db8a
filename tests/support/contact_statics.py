"""An independent oracle of a pressed arm's statics: the constrained equilibrium.

The paper's planar arm held by constant torques τ against a frictionless plane settles
where V(q) − τᵀq is least subject to its body staying at least its radius r from the
plane, V = ½ Σ K_i q_i² + Σ m_i g y_i (point masses at the chord midpoints, gravity −y).
Everything is written here from the arc geometry alone, without softmpc's kinematics,
dynamics or contact code; scipy's SLSQP solves it and its multipliers are the normal
forces [N] (the constraints are distances in metres).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize

SAMPLES = 400
"""Points per segment at which the body keeps its distance."""


class ArmData(NamedTuple):
    lengths: np.ndarray  # [m]
    masses: np.ndarray  # [kg]
    stiffness: np.ndarray  # [N·m/rad]
    radius: float  # [m]
    gravity: float  # [m/s²], along −y


def _arc(base: np.ndarray, phi: float, qi: float, length: float, f: np.ndarray) -> np.ndarray:
    """Points at fractions f of one segment: its sub-arc of length f L bends by f q and its
    chord, 2 sin(f q/2) L/q long, points along φ + f q/2 (clockwise from +y)."""
    bend = f * qi
    chord = 2.0 * np.sin(0.5 * bend) * length / qi if qi != 0.0 else f * length
    angle = phi + 0.5 * bend
    return base + np.stack((chord * np.sin(angle), chord * np.cos(angle)), axis=1)


def chord_points(q: np.ndarray, arm: ArmData, fractions: np.ndarray) -> np.ndarray:
    """Points at ``fractions`` of every segment's arc, shape (n·len(fractions), 2) [m].

    Segment i starts at the end of segment i−1 with its tangent turned clockwise from +y by
    φ = q_1 + … + q_{i−1}.
    """
    base, phi, points = np.zeros(2), 0.0, []
    for qi, length in zip(q, arm.lengths, strict=True):
        points.append(_arc(base, phi, float(qi), float(length), fractions))
        base = _arc(base, phi, float(qi), float(length), np.array([1.0]))[0]
        phi += float(qi)
    return np.concatenate(points)


def mass_heights(q: np.ndarray, arm: ArmData) -> np.ndarray:
    """y of each segment's point mass: the middle of its chord [m]."""
    ends = chord_points(q, arm, np.array([1.0]))
    starts = np.vstack(([0.0, 0.0], ends[:-1]))
    return 0.5 * (starts[:, 1] + ends[:, 1])


def energy(q: np.ndarray, tau: np.ndarray, arm: ArmData) -> float:
    """V(q) − τᵀq [J]."""
    elastic = 0.5 * float(np.sum(arm.stiffness * q * q))
    gravity = float(np.sum(arm.masses * arm.gravity * mass_heights(q, arm)))
    return elastic + gravity - float(tau @ q)


class Equilibrium(NamedTuple):
    q: np.ndarray
    """The settled bending angles [rad]."""
    normal_force: float
    """The plane's total normal force on the arm [N] (the sum of the multipliers)."""
    contact: np.ndarray
    """Where the body touches (the multiplier-weighted mean of the active points) [m]."""


def constrained_equilibrium(
    tau: np.ndarray, arm: ArmData, point: np.ndarray, normal: np.ndarray, q0: np.ndarray
) -> Equilibrium:
    """The least V(q) − τᵀq with every body point at least r from the plane n·(x − p) = 0.

    Args:
        tau: the held torques [N·m].
        arm: the arm.
        point, normal: a point of the plane and its unit normal (towards the arm), (2,).
        q0: a start that keeps the constraints.
    """
    fractions = np.linspace(0.0, 1.0, SAMPLES + 1)[1:]

    def clearance(q: np.ndarray) -> np.ndarray:
        return (chord_points(q, arm, fractions) - point) @ normal - arm.radius

    result = minimize(
        energy,
        q0,
        args=(tau, arm),
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": clearance}],
        options={"ftol": 1e-15, "maxiter": 500},
    )
    assert result.success, result.message
    multipliers = np.asarray(result.multipliers)
    points = chord_points(result.x, arm, fractions)
    force = float(multipliers.sum())
    contact = (multipliers[:, None] * points).sum(axis=0) / force
    return Equilibrium(result.x, force, contact)


def compliant_equilibrium(
    tau: np.ndarray,
    arm: ArmData,
    point: np.ndarray,
    normal: np.ndarray,
    stiffness: float,
    q0: np.ndarray,
    samples: int = 4000,
) -> Equilibrium:
    """The least V(q) − τᵀq + Σ_i (2/5) k δ_i^{5/2}, δ_i the deepest penetration of segment
    i's tube into the plane over ``samples`` points of its arc: the rest of an arm pressed
    into a compliant plane whose force is k δ^{3/2} at each segment's deepest point."""
    fractions = np.linspace(0.0, 1.0, samples + 1)

    def depths(q: np.ndarray) -> np.ndarray:
        clearance = (chord_points(q, arm, fractions) - point) @ normal - arm.radius
        return np.maximum(-clearance.reshape(len(q), -1).min(axis=1), 0.0)

    def total(q: np.ndarray) -> float:
        return energy(q, tau, arm) + float(np.sum(0.4 * stiffness * depths(q) ** 2.5))

    result = minimize(total, q0, method="BFGS", options={"gtol": 1e-12, "xrtol": 1e-14})
    force = float(np.sum(stiffness * depths(result.x) ** 1.5))
    return Equilibrium(result.x, force, np.full(2, np.nan))
