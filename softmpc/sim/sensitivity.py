"""Forward sensitivities of an open-loop rollout: S(t_k) = ∂x(t_k)/∂p.

The plant is advanced under a held input u_k (one row per period of Δt) by the implicit
midpoint rule with :data:`SUBSTEPS` fixed steps of h = Δt / SUBSTEPS per period,

    k = f(x + h/2 k, u_k; θ),  x⁺ = x + h k              (Newton's method)

and S by the exact derivative of that step (docs/identification.md, "Sensitivities"),
with x_m = x + h/2 k the midpoint:

    (I − h/2 A_m) S⁺ = (I + h/2 A_m) S + h (B_m ∂u_k/∂p + F_m)

A = ∂f/∂x and B = ∂f/∂u are analytical (the compiled core's derivatives and the actuator's
Jacobians); F = ∂f/∂θ is analytical for a stiffness or a damping (−M⁻¹ (∂K/∂θ q +
∂D/∂θ q̇) in the q̈ rows, :class:`LinearField`) and the forward difference of the vector
field at the same state for the other parameters of the model (a plant with the parameter
moved by :data:`FIELD_STEP` of its value, :class:`FieldDifference`: masses, inertias, the
actuator's gain and time constants). p may hold parameters of the model (F ≠ 0), of the
input (∂u/∂p ≠ 0) and the initial state (S(0) ≠ 0). S is the derivative of the computed
rollout itself, so it matches finite differences of that rollout to their own error. The
midpoint rule is A-stable: the stiff mode of a soft arm (|λ| up to ~10⁴ /s) does not limit
its step.

Supported plants: an arm (no rigid joints, no viscoelastic branches) on the compiled
backend with the ideal torque input or a :class:`~softmpc.model.actuators.PressureLag`
(with or without a lag; its transport delay is the caller's to apply to u).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import positive
from softmpc.errors import (
    InvalidParameterError,
    NonFiniteError,
    ShapeError,
    SimulationDiverged,
    SoftMPCTypeError,
)
from softmpc.model.actuators import IdealTorque, PressureLag
from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant, as_plant
from softmpc.sim.integrators.base import DQ_BOUND, Q_BOUND

__all__ = [
    "FIELD_STEP",
    "MODEL_PARAMETERS",
    "SUBSTEPS",
    "FieldDifference",
    "LinearField",
    "Rollout",
    "rollout",
    "rollout_sensitivities",
    "supports",
]

SUBSTEPS = 2
"""Midpoint steps per period: h = Δt / 2 (0.5 ms at 1 kHz), which keeps the rule's error
on the paper arm's 20 rad/s modes to ~(hω)²/24 ≈ 4e-6 of their phase per period."""

FIELD_STEP = 1e-7
"""The relative step of a model parameter in F's forward difference (its truncation error
~1e-7 of F, its rounding error ~1e-9)."""

MODEL_PARAMETERS = ("stiffness", "damping", "mass", "inertia", "gain", "tau_up", "tau_down")
"""The quantities :func:`rollout_sensitivities` differentiates by name: a segment's
(``stiffness2``: segment 2's; ``stiffness``: one column per segment) or a PressureLag's
(``gain1``, ``tau_up``, ...: per segment, as the actuator stores them)."""

_SEGMENT = ("stiffness", "damping", "mass", "inertia")


@dataclass(frozen=True)
class FieldDifference:
    """A parameter of the model as a perturbed plant: F = (f_plus − f) / step.

    Attributes:
        plus: the plant with the parameter moved by ``step``.
        step: the change of the parameter (in p's units).
    """

    plus: Plant
    step: float


@dataclass(frozen=True)
class LinearField:
    """A parameter that moves the dynamics' stiffness K and damping D (per coordinate).

    Attributes:
        stiffness: ∂K/∂p, shape (n,).
        damping: ∂D/∂p, shape (n,).
    """

    stiffness: np.ndarray
    damping: np.ndarray


@dataclass(frozen=True)
class Rollout:
    """A rollout and its sensitivities.

    Attributes:
        t: times t_k = k Δt [s], shape (N + 1,).
        x: the states x(t_k) = (q, q̇, z), shape (N + 1, nx).
        S: ∂x(t_k)/∂p, shape (N + 1, nx, P) (P = 0: none).
        labels: the name of each column of S.
        n: the number of coordinates (q = x[:, :n]).
    """

    t: np.ndarray
    x: np.ndarray
    S: np.ndarray
    labels: tuple[str, ...]
    n: int

    @property
    def q(self) -> np.ndarray:
        """q(t_k) [rad], shape (N + 1, n)."""
        return self.x[:, : self.n]

    @property
    def dq_dp(self) -> np.ndarray:
        """∂q(t_k)/∂p, shape (N + 1, n, P)."""
        return self.S[:, : self.n]


def supports(plant: Plant) -> str | None:
    """None if :func:`rollout` can differentiate ``plant``, else why not (a phrase)."""
    if plant.n_rigid:
        return "a plant with rigid joints"
    if plant.viscoelastic is not None:
        return "an arm with viscoelastic branches"
    if plant.environment is not None:
        return "a plant with an environment (contact)"
    compiled = plant.compiled()
    if compiled is None:
        return "a plant without the compiled core (backend 'numpy', or its actuator)"
    if not isinstance(plant.actuator, (IdealTorque, PressureLag)):
        return f"the {type(plant.actuator).__name__} actuator"
    return None


def rollout(
    plant: Plant,
    u: np.ndarray,
    x0: np.ndarray,
    dt: float,
    *,
    s0: np.ndarray | None = None,
    du: np.ndarray | None = None,
    fields: Sequence[tuple[int, FieldDifference | LinearField]] = (),
    substeps: int = SUBSTEPS,
) -> tuple[np.ndarray, np.ndarray]:
    """The rollout's states and sensitivities from the compiled core (no checks of shape
    beyond the core's; :func:`rollout_sensitivities` is the checked front end).

    Args:
        plant: a plant :func:`supports`.
        u: the command held over each period, shape (N, n_u).
        x0: the initial state, shape (nx,).
        dt: the period Δt [s].
        s0: S(0), shape (nx, P) (None: P = 0, no sensitivities).
        du: ∂u_k/∂p, shape (N, n_u, P) (None: zero).
        fields: (column, field) of each parameter of the model.
        substeps: midpoint steps per period.

    Returns:
        (x, S): shapes (N + 1, nx) and (N + 1, nx, P).

    Raises:
        SimulationDiverged: in a period, the state left the range of
            :func:`softmpc.simulate`, M(q) was not positive definite, or Newton's method
            did not converge (the message gives the time and the state the period started
            from), or a perturbed plant's did not hold (S not finite).
    """
    why = supports(plant)
    compiled = plant.compiled()
    if why is not None or compiled is None:
        raise SoftMPCTypeError(f"rollout sensitivities do not support {why}")
    nx = 2 * plant.n + plant.n_z
    s0 = np.zeros((nx, 0)) if s0 is None else s0
    if du is None:
        du = np.zeros((u.shape[0], plant.n_u, s0.shape[1]))
    differences, linear = [], []
    for column, field in fields:
        if isinstance(field, LinearField):
            linear.append((column, field.stiffness, field.damping))
            continue
        plus = field.plus.compiled()
        assert plus is not None  # the same kind of plant
        differences.append((plus.core, plus.actuator, column, field.step))
    status, period, x, S = compiled.core.rollout_sensitivities(
        x0, s0, u, du, dt, substeps, Q_BOUND, DQ_BOUND, compiled.actuator, differences, linear
    )
    if status != 0:
        reason = {
            1: f"the state left the range (finite, |q| <= 4π rad, |dq| <= {DQ_BOUND:g} rad/s)",
            2: "M(q) is not positive definite",
            4: "Newton's method of the midpoint step did not converge",
        }.get(status, f"status {status}")
        n, start = plant.n, x[period]
        raise SimulationDiverged(
            f"the rollout diverged in the period from t = {period * dt:.6g} s (the implicit "
            f"midpoint rule at h = {dt / substeps:g} s): {reason}; the period started from "
            f"q = {start[:n].tolist()} rad, dq = {start[n : 2 * n].tolist()} rad/s."
        )
    if not np.all(np.isfinite(S)):  # a perturbed plant's M(q) failed where the plant's held
        raise SimulationDiverged(
            "the rollout's sensitivities are not finite: a perturbed plant's M(q) is not "
            "positive definite at a state the plant reached"
        )
    return x, S


def _perturbed(arm: SoftArm, name: str, index: int, factor: float) -> SoftArm:
    """``arm`` with entry ``index`` of quantity ``name`` multiplied by ``factor``."""
    if name in _SEGMENT:
        segments = list(arm.segments)
        seg = segments[index]
        segments[index] = dataclasses.replace(seg, **{name: getattr(seg, name) * factor})
        return dataclasses.replace(arm, segments=tuple(segments))
    lag = arm.actuator
    assert isinstance(lag, PressureLag)
    values = np.array(getattr(lag, name), dtype=float)
    values = np.full(arm.n_segments, float(values)) if values.ndim == 0 else values
    values[index] *= factor
    changes: dict[str, Any] = {name: tuple(map(float, values))}
    actuator = dataclasses.replace(lag, **changes)
    return dataclasses.replace(arm, actuator=actuator)


def _field(
    plant: Plant, arm: SoftArm, name: str, index: int, value: float, backend: str
) -> FieldDifference | LinearField:
    """The field of quantity ``name`` of entry ``index`` (its value ``value``)."""
    if name in ("stiffness", "damping"):
        layout = plant.dynamics.layout
        moved = CurvatureDynamics(_perturbed(arm, name, index, 2.0), backend=backend).layout
        zero = np.zeros(plant.n)
        change = (getattr(moved, name) - getattr(layout, name)) / value
        return LinearField(change, zero) if name == "stiffness" else LinearField(zero, change)
    plus = Plant(CurvatureDynamics(_perturbed(arm, name, index, 1.0 + FIELD_STEP), backend=backend))
    return FieldDifference(plus, FIELD_STEP * value)


def _named_fields(
    plant: Plant, names: Sequence[str]
) -> list[tuple[str, FieldDifference | LinearField]]:
    """(label, difference) of each named model parameter (:data:`MODEL_PARAMETERS`)."""
    if not names:
        return []
    if not isinstance(plant.dynamics, CurvatureDynamics):
        raise SoftMPCTypeError("named parameters need a plant of a CurvatureDynamics")
    actuator = None if plant.ideal_torque else plant.actuator
    arm = dataclasses.replace(plant.arm, actuator=actuator)
    backend = plant.dynamics.backend.name
    result = []
    for raw in names:
        name = str(raw).rstrip("0123456789")
        digits = str(raw)[len(name) :]
        if name not in MODEL_PARAMETERS:
            raise InvalidParameterError(
                f"unknown parameter {raw!r} (known: {', '.join(MODEL_PARAMETERS)}, each "
                "optionally with a 1-based segment number)"
            )
        if name not in _SEGMENT and not isinstance(arm.actuator, PressureLag):
            raise InvalidParameterError(
                f"parameter {raw!r} belongs to a PressureLag actuator; the plant's arm has "
                f"{type(arm.actuator).__name__ if arm.actuator else 'the ideal torque input'}"
            )
        indices = range(arm.n_segments) if not digits else [int(digits) - 1]
        for i in indices:
            if not 0 <= i < arm.n_segments:
                raise InvalidParameterError(
                    f"parameter {raw!r}: the arm has segments 1-{arm.n_segments}, got {i + 1}"
                )
            value = (
                getattr(arm.segments[i], name)
                if name in _SEGMENT
                else float(
                    np.resize(np.asarray(getattr(arm.actuator, name), dtype=float), i + 1)[i]
                )
            )
            if value == 0.0:
                raise InvalidParameterError(
                    f"parameter {name}{i + 1} is 0; its step is relative to its value"
                )
            result.append((f"{name}{i + 1}", _field(plant, arm, name, i, value, backend)))
    return result


def rollout_sensitivities(
    plant: object,
    u: npt.ArrayLike,
    x0: npt.ArrayLike,
    dt: float,
    parameters: Sequence[str] = (),
    *,
    du: npt.ArrayLike | None = None,
    initial_state: bool = False,
    substeps: int = SUBSTEPS,
) -> Rollout:
    """An open-loop rollout of ``plant`` under the held input ``u`` and its sensitivities.

    The columns of S are, in order: each named parameter (∂x/∂value, in the value's
    units), each column of ``du`` (a parameter of the input), and with ``initial_state``
    each entry of x0 (∂x/∂x0).

    Args:
        plant: a :class:`~softmpc.model.plant.Plant` (or dynamics) that the method
            supports (module docstring).
        u: the command held over each period, shape (N, n_u) (torques [N·m] or the
            actuator's commands); for a PressureLag with a delay, u already delayed.
        x0: the initial state (q0, q̇0, z0), shape (nx,) (:meth:`Plant.initial_state`).
        dt: the period Δt [s], > 0.
        parameters: names of :data:`MODEL_PARAMETERS` (``"stiffness"``, ``"mass2"``).
        du: ∂u_k/∂p of parameters of the input, shape (N, n_u, k) (None: none).
        initial_state: add the nx columns ∂x/∂x0.
        substeps: midpoint steps per period, >= 1.

    Returns:
        The :class:`Rollout` (t, x, S, labels).

    Raises:
        SoftMPCTypeError: a plant the method does not support (the message says why).
        InvalidParameterError: an unknown parameter, one the plant lacks, a bad dt or
            substeps.
        ShapeError: u, x0 or du of the wrong shape.
        NonFiniteError: u or x0 not finite.
        SimulationDiverged: the rollout diverged (the period is named).
    """
    the_plant = as_plant(plant)
    why = supports(the_plant)
    if why is not None:
        raise SoftMPCTypeError(f"rollout sensitivities do not support {why}")
    step = positive(dt, "dt", "s")
    if not isinstance(substeps, int) or substeps < 1:
        raise InvalidParameterError(f"substeps must be an integer >= 1, got {substeps!r}")
    nx, nu = 2 * the_plant.n + the_plant.n_z, the_plant.n_u
    commands = np.asarray(u, dtype=float)
    if commands.ndim != 2 or commands.shape[1] != nu or commands.shape[0] < 1:
        raise ShapeError(f"u must have shape (N >= 1, {nu}), got {commands.shape}")
    start = np.asarray(x0, dtype=float)
    if start.shape != (nx,):
        raise ShapeError(f"x0 must have shape ({nx},) = (q, dq, z), got {start.shape}")
    if not (np.all(np.isfinite(commands)) and np.all(np.isfinite(start))):
        raise NonFiniteError("u and x0 must be finite")
    named = _named_fields(the_plant, parameters)
    labels = [label for label, _ in named]
    k_in = 0
    if du is not None:
        given = np.asarray(du, dtype=float)
        if given.ndim != 3 or given.shape[:2] != commands.shape:
            raise ShapeError(
                f"du must have shape (N, n_u, k) = ({commands.shape[0]}, {nu}, k), got "
                f"{given.shape}"
            )
        k_in = given.shape[2]
        labels += [f"du{j + 1}" for j in range(k_in)]
    p0 = len(named)
    P = p0 + k_in + (nx if initial_state else 0)
    s0 = np.zeros((nx, P))
    dU = np.zeros((commands.shape[0], nu, P))
    if du is not None:
        dU[:, :, p0 : p0 + k_in] = given
    if initial_state:
        s0[:, p0 + k_in :] = np.eye(nx)
        labels += [f"x0_{i + 1}" for i in range(nx)]
    x, S = rollout(
        the_plant,
        commands,
        start,
        step,
        s0=s0,
        du=dU,
        fields=[(j, d) for j, (_, d) in enumerate(named)],
        substeps=substeps,
    )
    t = step * np.arange(commands.shape[0] + 1)
    return Rollout(t, x, S, tuple(labels), the_plant.n)
