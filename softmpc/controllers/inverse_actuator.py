"""Any torque controller on an actuated plant, through the actuator's inverse static map.

A torque controller returns τ [N·m]; a pressure-commanded chamber (:class:`PressureLag`)
gives τ = (g + g_q q) p at steady state (p = p_cmd once the lag has settled), so the command
that gives τ when it has arrived is

    p_cmd = τ / (g + g_q q),   clipped to [p_min, p_max]

(antagonistic chambers: the positive part of τ to the chamber that bends towards +q, the
negative part to the other). The lag itself is not compensated: that is what an
actuator-aware controller is for. Where g + g_q q <= 0 a chamber cannot give τ of that
sign, and the command is p_min.

Chambers at angles around a spatial segment (τ = G p, eqs. (S14)-(S15)) are more than its
coordinates (three chambers, two bending coordinates) or as many (with elongation), and
their pressures are bounded. Segment by segment, with G_s its block, the command is the
least-pressure answer of the bounded least-squares problem

    minimise ‖G_s p − τ_s‖² / τ̄² + ε ‖p‖² / p̄²   subject to   p_min ≤ p ≤ p_max,

τ̄ = p̄ max|G_s| and p̄ = max(p_max − p_min) its scales and ε = :data:`LEAST_PRESSURE`: a
torque the chambers can give is met to a relative ~ε with the smallest pressures among
the answers (three chambers at 120°: the chamber the bend points at stays at p_min); one
they cannot give is met as closely as the bounds allow.

It is solved exactly by its faces (:func:`bounded_least_squares`): the objective is
strictly convex (ε > 0), so its minimiser is the minimiser of the objective on the affine
hull of the face of the box whose relative interior holds it, and every other face's
minimiser that lies in the box has an objective at least as large. Each of the 3^k faces
(each chamber free, at p_min or at p_max) is one small least-squares problem; all of them
are solved at once (one stacked solve of their augmented normal systems), and the
feasible one of least objective is the answer: 27 problems for three chambers, 81 for four.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from softmpc.controllers.base import (
    Controller,
    Reference,
    controller_dt,
    objective_of,
    update_inner_model,
)
from softmpc.errors import SoftMPCTypeError
from softmpc.model.actuators import IdealTorque, PressureLag, Tendons
from softmpc.model.actuators.chambers import ChamberMap
from softmpc.model.plant import Plant, as_plant

__all__ = [
    "LEAST_PRESSURE",
    "InverseActuator",
    "bounded_least_squares",
    "chamber_pressures",
    "tendon_tensions",
]

LEAST_PRESSURE = 1e-12
"""ε of the spatial chambers' least-pressure problem (module docstring): the weight of the
scaled pressures against the scaled torque error."""

FACE_BATCH = 4096
"""The most faces :func:`bounded_least_squares` solves in one stacked call (bounds its
memory for many chambers: 3^k faces per problem)."""


@functools.cache
def _faces(k: int) -> np.ndarray:
    """Every face of a k-dimensional box: 0 free, 1 at the lower bound, 2 at the upper,
    shape (3^k, k)."""
    return np.indices((3,) * k).reshape(k, -1).T


def bounded_least_squares(
    matrix: np.ndarray, target: np.ndarray, low: np.ndarray, high: np.ndarray, weight: float
) -> np.ndarray:
    """argmin ‖A x − b‖² + w ‖x‖² over low ≤ x ≤ high, exactly, by the faces of the box
    (module docstring), for a batch of problems at once.

    On a face with the fixed entries x_c at their bounds, the free ones solve the scaled
    augmented system ``[[√w I, A_f], [A_fᵀ, −√w I]] (r / √w, x_f) = (b − A_c x_c, 0)`` (r
    the residual), whose condition number is sqrt((σ_max² + w) / w) even where A_f is rank
    deficient, against (σ_max² + w) / w for the normal equations.

    Args:
        matrix: A of each problem, shape (S, m, k).
        target: b, shape (S, m).
        low: lower bounds, shape (S, k).
        high: upper bounds, shape (S, k), >= low.
        weight: w > 0 (the objective's strict convexity).

    Returns:
        x of each problem, shape (S, k), within [low, high].
    """
    count, m, k = matrix.shape
    best = low.copy()  # each problem's vertex at ``low`` is feasible
    best_value = np.full(count, np.inf)
    faces = _faces(k)
    for start in range(0, faces.shape[0], FACE_BATCH):
        face = faces[start : start + FACE_BATCH]  # (F, k)
        system, fixed, free = _face_systems(matrix, low, high, weight, face)
        x = np.linalg.solve(system, _face_rhs(matrix, target, fixed)[..., None])[..., m:, 0]
        _keep_best(np.where(free, x, fixed), matrix, target, low, high, weight, best, best_value)
    return best


def _face_systems(
    matrix: np.ndarray, low: np.ndarray, high: np.ndarray, weight: float, face: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each problem's augmented system on each face (S, F, m+k, m+k), the fixed entries'
    values (S, F, k) and which entries are free (S, F, k)."""
    count, m, k = matrix.shape
    root = math.sqrt(weight)
    rows, columns = np.arange(m), m + np.arange(k)
    free = np.broadcast_to(face == 0, (count, *face.shape))  # (S, F, k)
    fixed = np.where(face == 1, low[:, None, :], np.where(face == 2, high[:, None, :], 0.0))
    a = matrix[:, None, :, :] * free[:, :, None, :]  # free columns, (S, F, m, k)
    system = np.zeros((count, face.shape[0], m + k, m + k))
    system[..., rows, rows] = root
    system[..., :m, m:] = a
    system[..., m:, :m] = np.swapaxes(a, -1, -2)
    system[..., columns, columns] = np.where(free, -root, 1.0)  # a fixed entry's pin
    return system, fixed, free


def _face_rhs(matrix: np.ndarray, target: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """The augmented systems' right-hand sides (b − A_c x_c, x_c), (S, F, m+k)."""
    transposed = np.swapaxes(matrix, -1, -2)[:, None, :, :]  # (S, 1, k, m)
    rest = target[:, None, :] - (fixed[..., None, :] @ transposed)[..., 0, :]
    return np.concatenate((rest, fixed), axis=-1)


def _keep_best(
    x: np.ndarray,
    matrix: np.ndarray,
    target: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    weight: float,
    best: np.ndarray,
    best_value: np.ndarray,
) -> None:
    """Update ``best`` (S, k) and ``best_value`` (S,) with the feasible face minimiser x
    (S, F, k) of least objective, where it is lower."""
    count = matrix.shape[0]
    transposed = np.swapaxes(matrix, -1, -2)[:, None, :, :]
    inside = np.all((x >= low[:, None, :]) & (x <= high[:, None, :]), axis=-1)
    residual = (x[..., None, :] @ transposed)[..., 0, :] - target[:, None, :]
    value = (residual * residual).sum(axis=-1) + weight * (x * x).sum(axis=-1)
    value = np.where(inside, value, np.inf)
    i = np.argmin(value, axis=1)
    chosen = value[np.arange(count), i]
    better = chosen < best_value
    best[better] = x[np.arange(count), i][better]
    best_value[better] = chosen[better]


def chamber_pressures(
    chambers: ChamberMap,
    layout: tuple[tuple[float, int], ...],
    tau: np.ndarray,
    p_min: np.ndarray,
    p_max: np.ndarray,
) -> np.ndarray:
    """The least pressures [Pa] within [p_min, p_max] that give τ [N·m] (module docstring).

    Args:
        chambers: the arm's chamber map (G), k chambers per segment.
        layout: (length [m], coordinates) per segment.
        tau: the generalized forces wanted, shape (coordinates,).
        p_min: lowest pressures, shape (k · segments,) [Pa].
        p_max: highest pressures, shape (k · segments,) [Pa].

    Returns:
        The pressures, shape (k · segments,), segment by segment.
    """
    k, segments = chambers.k, len(layout)
    rows = max(coordinates for _, coordinates in layout)
    matrix = np.zeros((segments, rows, k))
    target = np.zeros((segments, rows))
    low = p_min.reshape(segments, k)
    high = p_max.reshape(segments, k)
    p_scale = np.max(high - low, axis=1)
    row = 0
    for j, (_, coordinates) in enumerate(layout):
        block = chambers.matrix[row : row + coordinates, j * k : (j + 1) * k] * p_scale[j]
        tau_scale = float(np.max(np.abs(block)))
        matrix[j, :coordinates] = block / tau_scale
        target[j, :coordinates] = tau[row : row + coordinates] / tau_scale
        row += coordinates
    scale = p_scale[:, None]
    answer = bounded_least_squares(matrix, target, low / scale, high / scale, LEAST_PRESSURE)
    result: np.ndarray = np.clip(answer * scale, low, high).reshape(-1)
    return result


def tendon_tensions(tendons: Tendons, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The least tensions [N] within [0, tension_max] whose frictionless moment arms give
    τ [N·m] at q: the problem of :func:`chamber_pressures` over all tendons at once,
    minimise ‖G T − τ‖² / τ̄² + ε ‖T‖² / T̄² (G = :meth:`Tendons.moment_arms`, τ̄ =
    T̄ max|G|, T̄ the largest tension_max, ε = :data:`LEAST_PRESSURE`): a cable only pulls,
    so antagonistic and redundant tendons resolve to the least tensions that give τ (a
    slack tendon where the other side pulls), and a τ they cannot give is met as closely
    as the box allows.

    Solved on the faces of the box as :func:`bounded_least_squares` (G is constant, so each
    face's augmented system is inverted once per set of tendons), walking from face to face
    by the active-set rule rather than trying every face: from all tendons free, the free
    ones outside the box go to the bound they cross; at a face whose free tensions lie
    inside, a tendon at a bound whose KKT multiplier has the wrong sign (the objective's
    gradient pointing into the box) is freed, the most wrong first; the face where none is
    left is the optimum (the problem is strictly convex). After 4 m steps without one (a
    cycle on a degenerate problem) every face is tried, as :func:`bounded_least_squares`.

    Args:
        tendons: the tendons, sized for the arm.
        q: the coordinates (unused by the frictionless map; kept for a map that bends).
        tau: the generalized forces wanted, shape (n,).

    Returns:
        The tension commands, shape (m,).
    """
    del q
    faces = _tendon_faces(tendons)
    matrix, high, t_scale, tau_scale, inverse, fixed, free, gain, offset, hessian = faces
    A, upper = matrix[0], high[0]
    k = A.shape[1]
    target = np.asarray(tau, dtype=float) / tau_scale
    hessian_target = A.T @ target
    bounds = upper.tolist()
    state = [0] * k  # 0 free, 1 at 0, 2 at the upper bound (k is small: Python scalars)
    tolerance = 1e-12 * max(1.0, float(np.abs(target).max()))
    x: np.ndarray | None = None
    for _ in range(4 * k):
        face = 0
        for entry in state:  # the face's index in _faces(k)
            face = 3 * face + entry
        x = gain[face] @ target + offset[face]  # the face's minimiser, pinned entries exact
        values, moved = x.tolist(), False
        for i in range(k):
            if state[i] == 0 and (values[i] < 0.0 or values[i] > bounds[i]):
                state[i], moved = (1 if values[i] < 0.0 else 2), True
        if moved:
            continue
        gradient = (hessian @ x - hessian_target).tolist()  # half the objective's
        worst, size = -1, tolerance
        for i in range(k):
            wrong = -gradient[i] if state[i] == 1 else gradient[i] if state[i] == 2 else 0.0
            if wrong > size:
                worst, size = i, wrong
        if worst < 0:
            break
        state[worst] = 0
    else:  # no optimum within 4 m steps: try every face
        x = None
    if x is None:
        k_faces = _face_rhs(matrix, target[None], fixed)[..., None]
        solved = (inverse @ k_faces)[..., -k:, 0]
        best, value = np.zeros((1, k)), np.full(1, np.inf)
        _keep_best(np.where(free, solved, fixed), matrix, target[None], np.zeros((1, k)), high,
                   LEAST_PRESSURE, best, value)  # fmt: skip
        x = best[0]
    result: np.ndarray = np.minimum(np.maximum(x, 0.0), upper) * t_scale
    return result


@functools.lru_cache(maxsize=16)
def _tendon_faces(tendons: Tendons) -> tuple[Any, ...]:
    """The scaled problem of :func:`tendon_tensions` for these tendons, its faces' inverted
    augmented systems (one problem, 3^m faces) and each face's minimiser as an affine map
    of the scaled torque (gain (3^m, m, n), offset (3^m, m)), and half the objective's
    Hessian AᵀA + ε I."""
    G = tendons.moment_arms()
    t_max = tendons.command(np.full(tendons.n_tendons, np.inf))
    t_scale = float(np.max(t_max))
    block = G * t_scale
    tau_scale = float(np.max(np.abs(block)))
    matrix = (block / tau_scale)[None]
    high = (t_max / t_scale)[None]
    low = np.zeros_like(high)
    system, fixed, free = _face_systems(matrix, low, high, LEAST_PRESSURE, _faces(G.shape[1]))
    inverse = np.linalg.inv(system)
    # a face's minimiser is affine in the target b: x = gain b + offset, the augmented
    # system's solution for the right-hand side (b − A_c x_c, x_c) split into its two parts
    n = matrix.shape[1]
    gain = inverse[0, :, n:, :n]  # (faces, k, n)
    pinned_rhs = _face_rhs(matrix, np.zeros((1, n)), fixed)[0]  # (−A_c x_c, x_c), (faces, n+k)
    offset = (inverse[0] @ pinned_rhs[..., None])[:, n:, 0]
    offset = np.where(free[0], offset, fixed[0])  # the pinned entries exactly
    hessian = matrix[0].T @ matrix[0] + LEAST_PRESSURE * np.eye(matrix.shape[2])
    return matrix, high, t_scale, tau_scale, inverse, fixed, free, gain, offset, hessian


class InverseActuator:
    """``torque_controller`` commanding ``plant``'s actuator through its static map.

    Args:
        torque_controller: any controller returning τ [N·m], shape (n,).
        plant: the plant (a Plant or a CurvatureDynamics); its actuator an
            :class:`IdealTorque` (then τ passes through), a :class:`PressureLag` or
            :class:`Tendons` (their least tensions, :func:`tendon_tensions`; the friction
            is not compensated).

    Attributes:
        controller: the wrapped torque controller.
        actuator: the plant's actuator.
        dt: the wrapped controller's period [s] (None if it has none).

    Raises:
        SoftMPCTypeError: an actuator without a static map from command to torque (a
            valve's opening sets a flow, not a pressure).
    """

    def __init__(self, torque_controller: Controller, plant: Plant | object) -> None:
        self.controller = torque_controller
        self.actuator = as_plant(plant).actuator
        if not isinstance(self.actuator, IdealTorque | PressureLag | Tendons):
            raise SoftMPCTypeError(
                "InverseActuator needs an actuator with a static map from command to torque "
                f"(IdealTorque, PressureLag or Tendons), got {type(self.actuator).__name__} (its "
                "command sets a flow: close a pressure loop around it first)"
            )
        self.dt = controller_dt(torque_controller)

    @property
    def last_objective(self) -> float | None:
        """The wrapped controller's ``last_objective`` (None if it has none)."""
        return objective_of(self.controller)

    def reset(self) -> None:
        """Reset the wrapped controller."""
        self.controller.reset()

    def update_model(self, model: object) -> None:
        """Hand ``model`` to the wrapped controller's ``update_model``, and invert the
        chambers of ``model.arm`` (an estimator's adapted arm: its gain) from now on.

        Raises:
            SoftMPCTypeError: the wrapped controller holds no model to update.
        """
        update_inner_model(self.controller, model)
        arm = getattr(model, "arm", None) if isinstance(self.actuator, PressureLag) else None
        if arm is not None and isinstance(arm.actuator, PressureLag):
            self.actuator = arm.actuator

    def torque_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The torques the chambers can give at q = 0, (τ_min, τ_max) [N·m], shape (n,) each.

        One chamber per segment: [g p_min, g p_max]; antagonistic: [−g p_max, g p_max]
        (the other chamber at p_min = 0 gives the extremes). The box of a torque
        controller (ConstrainedMPC) within which the inverse map is not clipped; with
        g_q ≠ 0 the box changes with bending and this is its value straight.

        Raises:
            SoftMPCTypeError: the ideal torque input, which has no box, or chambers at
                angles around a spatial segment, whose torques are not a box either.
        """
        actuator = self.actuator
        if isinstance(actuator, Tendons):
            raise SoftMPCTypeError(
                "tendons have no torque box (their torques fill the cone of their moment "
                "arms); give the torque controller limits of its own (tau_min and tau_max, "
                "--tau-limit on the command line) or one that needs none"
            )
        if not isinstance(actuator, PressureLag):
            raise SoftMPCTypeError("the ideal torque input has no torque limits")
        if actuator.chamber_map is not None:
            raise SoftMPCTypeError(
                "chambers at angles around a spatial segment have no torque box (their "
                "torques fill a polygon in (bx, by)); give the torque controller no box"
            )
        gain, _, p_min, p_max = actuator.static_map_parameters()
        n = actuator.n
        low, high = (
            np.broadcast_to(p_min, (actuator.n_inputs,)),
            np.broadcast_to(p_max, (actuator.n_inputs,)),
        )
        g = np.broadcast_to(gain, (n,))
        if actuator.antagonistic:
            tau_min = g * low[:n] - g * high[n:]
            tau_max = g * high[:n] - g * low[n:]
        else:
            tau_min, tau_max = g * low, g * high
        return np.minimum(tau_min, tau_max), np.maximum(tau_min, tau_max)

    def command(self, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The actuator command that gives τ [N·m] at steady state, shape (n_inputs,)."""
        actuator = self.actuator
        if isinstance(actuator, Tendons):
            return tendon_tensions(actuator, q, tau)
        if not isinstance(actuator, PressureLag):
            return tau  # the ideal torque input
        gain, gain_q, p_min, p_max = actuator.static_map_parameters()
        chambers = actuator.chamber_map
        if chambers is not None:
            size = actuator.n_inputs
            low = np.broadcast_to(p_min, (size,)).astype(float)
            high = np.broadcast_to(p_max, (size,)).astype(float)
            return chamber_pressures(chambers, actuator.segment_layout, tau, low, high)
        effective = gain + gain_q * q
        positive = effective > 0.0
        safe = np.where(positive, effective, 1.0)
        if actuator.antagonistic:
            wanted = np.concatenate((np.maximum(tau, 0.0), np.maximum(-tau, 0.0)))
            pressure = wanted / np.concatenate((safe, safe))
            positive = np.concatenate((positive, positive))
        else:
            pressure = tau / safe
        pressure = np.where(positive, pressure, -np.inf)
        result: np.ndarray = np.clip(pressure, p_min, p_max)
        return result

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        """The wrapped controller's τ at (t, q, q̇), as the actuator's command."""
        tau = np.asarray(self.controller(t, q, dq, reference), dtype=float)
        return self.command(q, tau)
