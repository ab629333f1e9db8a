"""NonlinearMPC's settings, in four groups: the shooting grid, the cost, the constraints and
the solver (:class:`NonlinearMPCSettings`).

Each group is a frozen dataclass that checks its values in ``__post_init__``; its field
defaults are :class:`~softmpc.controllers.nonlinear_mpc.controller.NonlinearMPC`'s
keyword defaults (written once, here). The values that need the plant (the default
weights, the command box, the curvature bounds' shape, the world's dimension of the tip
target and the obstacles) are resolved against it by :meth:`CostSettings.weights`,
:meth:`CostSettings.target`, :meth:`ConstraintSettings.command_box`,
:meth:`ConstraintSettings.curvature_box` and :meth:`ConstraintSettings.world_obstacles`.
docs/control.md, "NonlinearMPC", has the formulation the names refer to ((N1)-(N9)).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector, non_negative, positive, positive_int
from softmpc.controllers.nonlinear_mpc.problem import (
    WORLD_DIMENSIONS,
    Circle,
    HalfPlane,
    Obstacle,
    OcpWeights,
    Sphere,
    world_dimension,
    world_vector,
)
from softmpc.errors import InvalidParameterError, NonFiniteError, ShapeError, SoftMPCTypeError
from softmpc.model.actuators import PressureLag, Tendons, ValveChamber
from softmpc.model.plant import Plant

__all__ = [
    "EFFORT_WEIGHT",
    "RATE_WEIGHT",
    "TERMINAL_FACTOR",
    "TRACKING_WEIGHT",
    "VELOCITY_WEIGHT",
    "ConstraintSettings",
    "CostSettings",
    "NonlinearMPCSettings",
    "ShootingSettings",
    "SolverSettings",
]

TRACKING_WEIGHT = 1.0
"""w of (N3a) [1/rad²]; in tip mode w / L² [1/m²] with L the arm's length."""

VELOCITY_WEIGHT = 1e-6
"""w_q̇ [s²/rad²]."""

EFFORT_WEIGHT = 1e-4
"""w_u [1/(N·m)²] on the torque; on an actuator's command, divided by its torque per unit²."""

RATE_WEIGHT = 1e-2
"""w_Δ [1/(N·m)²], like EFFORT_WEIGHT."""

TERMINAL_FACTOR = 10.0
"""w_N / w."""

MAX_HORIZON = 1000
"""The largest number of shooting intervals N."""


@dataclass(frozen=True)
class ShootingSettings:
    """The multiple-shooting grid.

    Attributes:
        horizon: N, the number of shooting intervals, an integer in [1, 1000].
        interval: h, the length of each [s], > 0 (a whole number of control periods or not).

    Raises:
        SoftMPCTypeError, InvalidParameterError: a value out of range.
    """

    horizon: int = 20
    interval: float = 5e-3

    def __post_init__(self) -> None:
        N = positive_int(self.horizon, "horizon")
        if N > MAX_HORIZON:
            raise InvalidParameterError(
                f"horizon must be an integer in [1, {MAX_HORIZON}], got {N}"
            )
        object.__setattr__(self, "horizon", N)
        object.__setattr__(self, "interval", positive(self.interval, "interval", "s"))


@dataclass(frozen=True)
class CostSettings:
    """The objective (N2)-(N3): what is tracked and the weights (None: the default).

    Attributes:
        tip_target: p* = (x, y) [m] (a planar arm) or (x, y, z) [m] (a spatial arm) for
            the tip (tip mode; kept as a tuple), or None (curvature mode).
        tracking_weight: w [1/rad²] (tip mode: [1/m²]), > 0; None: TRACKING_WEIGHT
            (divided by the arm's length² in tip mode).
        velocity_weight: w_q̇ [s²/rad²], ≥ 0. An arm of many segments needs more than
            the default (docs/control.md, "Long, stiff arms").
        effort_weight: w_u [1/(command unit)²], ≥ 0; None: EFFORT_WEIGHT per unit of the
            plant's command.
        rate_weight: w_Δ [1/(command unit)²], ≥ 0 (w_u + w_Δ > 0); None: RATE_WEIGHT
            likewise.
        terminal_weight: w_N [as tracking_weight], ≥ 0; None: TERMINAL_FACTOR w.

    Raises:
        ShapeError, NonFiniteError: a tip target that is not a finite (x, y) or (x, y, z).
        InvalidParameterError: a weight out of range.
    """

    tip_target: npt.ArrayLike | None = None
    tracking_weight: float | None = None
    velocity_weight: float = VELOCITY_WEIGHT
    effort_weight: float | None = None
    rate_weight: float | None = None
    terminal_weight: float | None = None

    def __post_init__(self) -> None:
        if self.tip_target is not None:
            target = world_vector(self.tip_target, "tip_target", WORLD_DIMENSIONS)
            object.__setattr__(self, "tip_target", tuple(float(x) for x in target))
        unit = "1/m²" if self.tip_mode else "1/rad²"
        checks = {
            "tracking_weight": lambda v: positive(v, "tracking_weight", unit),
            "velocity_weight": lambda v: non_negative(v, "velocity_weight", "s²/rad²"),
            "effort_weight": lambda v: non_negative(v, "effort_weight"),
            "rate_weight": lambda v: non_negative(v, "rate_weight"),
            "terminal_weight": lambda v: non_negative(v, "terminal_weight"),
        }
        for name, check in checks.items():
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, check(value))

    @property
    def tip_mode(self) -> bool:
        """Whether the tip is put on a point (else the curvature reference is tracked)."""
        return self.tip_target is not None

    def target(self, plant: Plant) -> np.ndarray | None:
        """p* as an array in ``plant``'s arm's world, shape (d,) [m], or None (curvature mode).

        Raises:
            InvalidParameterError: a target whose dimension is not the world's (2 for a
                planar arm, 3 for a spatial one).
        """
        if self.tip_target is None:
            return None
        target = np.array(self.tip_target, dtype=float)
        _check_dimension("tip_target", target.shape[0], plant, f"{target.tolist()} m")
        return target

    def weights(self, plant: Plant) -> OcpWeights:
        """The weights of (N3) for ``plant``, the defaults filled in.

        Raises:
            InvalidParameterError: w_u + w_Δ = 0 (the QP would not be strictly convex).
        """
        if self.tracking_weight is None:
            length = float(np.sum(plant.arm.lengths))
            w = TRACKING_WEIGHT / length**2 if self.tip_mode else TRACKING_WEIGHT
        else:
            w = self.tracking_weight
        gain2 = _torque_per_unit(plant) ** 2
        w_u = EFFORT_WEIGHT * gain2 if self.effort_weight is None else self.effort_weight
        w_du = RATE_WEIGHT * gain2 if self.rate_weight is None else self.rate_weight
        if w_u + w_du <= 0.0:
            raise InvalidParameterError(
                "effort_weight + rate_weight must be > 0 (a strictly convex QP), got "
                f"effort_weight = {w_u!r} and rate_weight = {w_du!r}"
            )
        w_n = TERMINAL_FACTOR * w if self.terminal_weight is None else self.terminal_weight
        return OcpWeights(
            tracking=w, velocity=self.velocity_weight, effort=w_u, rate=w_du, terminal=w_n
        )


@dataclass(frozen=True)
class ConstraintSettings:
    """The constraints (N4), (N8), (N9) and the penalties of their relaxation.

    Attributes:
        u_min: lower command bound, scalar or (nu,) (None: the actuator's, −∞ for torques).
        u_max: upper command bound (None: the actuator's, +∞ for torques).
        q_min: lower curvature bound [rad], scalar or (n,), or None.
        q_max: upper curvature bound [rad], scalar or (n,), or None.
        obstacles: circles (spheres) and half-planes (half-spaces): :class:`Circle`,
            :class:`Sphere`, :class:`HalfPlane`, or the tuples ``("circle", centre, r)``,
            ``("sphere", (x, y, z), r)`` and ``("half-plane", normal, b)`` (centre and
            normal of 2 entries for a planar arm, 3 for a spatial one).
        point_fractions: where the constrained points lie on each segment, as fractions
            of its arc length in (0, 1] (1: the segment's end), sorted, without repeats.
        slack_weight: ρ₁, the L1 penalty of a relaxed state constraint [cost/m], > 0.
        slack_quadratic: ρ₂, its quadratic penalty [cost/m²], > 0.

    Raises:
        SoftMPCTypeError: an obstacle of the wrong type.
        InvalidParameterError: an obstacle, a fraction or a penalty out of range.
    """

    u_min: npt.ArrayLike | None = None
    u_max: npt.ArrayLike | None = None
    q_min: npt.ArrayLike | None = None
    q_max: npt.ArrayLike | None = None
    obstacles: Sequence[Any] = ()
    point_fractions: Sequence[float] = (1.0,)
    slack_weight: float = 1e3
    slack_quadratic: float = 1e3

    def __post_init__(self) -> None:
        object.__setattr__(self, "obstacles", tuple(_obstacle(o) for o in self.obstacles))
        object.__setattr__(self, "point_fractions", _fractions(self.point_fractions))
        object.__setattr__(
            self, "slack_weight", positive(self.slack_weight, "slack_weight", "cost/m")
        )
        object.__setattr__(
            self,
            "slack_quadratic",
            positive(self.slack_quadratic, "slack_quadratic", "cost/m²"),
        )

    def command_box(self, plant: Plant) -> tuple[np.ndarray, np.ndarray]:
        """(u_min, u_max) of (N8) for ``plant``'s commands, each shape (nu,).

        Raises:
            ShapeError, NonFiniteError: a bound of the wrong shape or NaN.
            InvalidParameterError: u_min >= u_max for some entry.
        """
        nu = plant.n_u
        actuator = plant.actuator
        if isinstance(actuator, PressureLag | ValveChamber | Tendons):
            low, high = actuator.command_box()  # pressures, valve openings, tensions
        else:
            low, high = np.full(nu, -np.inf), np.full(nu, np.inf)
        lo = _bound(self.u_min, "u_min", nu, np.asarray(low, dtype=float))
        hi = _bound(self.u_max, "u_max", nu, np.asarray(high, dtype=float))
        if np.any(lo >= hi):
            raise InvalidParameterError(
                f"u_min must be < u_max entry by entry, got u_min = {lo.tolist()} and "
                f"u_max = {hi.tolist()}"
            )
        return lo, hi

    def world_obstacles(self, plant: Plant) -> tuple[Obstacle, ...]:
        """The obstacles, checked to lie in ``plant``'s arm's world.

        Raises:
            InvalidParameterError: an obstacle whose dimension is not the world's (2 for a
                planar arm, 3 for a spatial one).
        """
        obstacles: tuple[Obstacle, ...] = tuple(self.obstacles)
        for i, obstacle in enumerate(obstacles):
            vector = obstacle.centre if isinstance(obstacle, Circle) else obstacle.normal
            what = "centre" if isinstance(obstacle, Circle) else "normal"
            _check_dimension(
                f"obstacles[{i}] ({type(obstacle).__name__})",
                obstacle.dimension,
                plant,
                f"{what} {vector.tolist()}",
            )
        return obstacles

    def curvature_box(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(q_min, q_max) of (N9) for ``n`` segments [rad], each shape (n,) (±∞: none).

        Raises:
            ShapeError, NonFiniteError: a bound of the wrong shape or NaN.
            InvalidParameterError: q_min >= q_max for some segment.
        """
        lo = _bound(self.q_min, "q_min", n, np.full(n, -np.inf))
        hi = _bound(self.q_max, "q_max", n, np.full(n, np.inf))
        if np.any(lo >= hi):
            raise InvalidParameterError(
                f"q_min must be < q_max [rad] entry by entry, got q_min = {lo.tolist()} and "
                f"q_max = {hi.tolist()}"
            )
        return lo, hi


@dataclass(frozen=True)
class SolverSettings:
    """The QP solver's and the SQP's settings.

    Attributes:
        eps_abs: the QP solver's tolerance (> 0).
        qp_max_iter: the QP solver's iteration limit (≥ 1).
        initial_iterations: SQP iterations at the first step after a reset (≥ 1).

    Raises:
        SoftMPCTypeError, InvalidParameterError: a value out of range.
    """

    eps_abs: float = 1e-9
    qp_max_iter: int = 1000
    initial_iterations: int = 10

    def __post_init__(self) -> None:
        object.__setattr__(self, "eps_abs", positive(self.eps_abs, "eps_abs"))
        object.__setattr__(self, "qp_max_iter", positive_int(self.qp_max_iter, "qp_max_iter"))
        object.__setattr__(
            self, "initial_iterations", positive_int(self.initial_iterations, "initial_iterations")
        )


@dataclass(frozen=True)
class NonlinearMPCSettings:
    """Every setting of a NonlinearMPC but its control period, by group.

    ``NonlinearMPC.from_settings(dyn, settings, dt=...)`` builds from one;
    ``NonlinearMPC(dyn, **settings.keywords())`` is the same controller.
    """

    shooting: ShootingSettings = field(default_factory=ShootingSettings)
    cost: CostSettings = field(default_factory=CostSettings)
    constraints: ConstraintSettings = field(default_factory=ConstraintSettings)
    solver: SolverSettings = field(default_factory=SolverSettings)

    def keywords(self) -> dict[str, Any]:
        """The settings as NonlinearMPC's keyword arguments (every group's fields)."""
        groups = (self.shooting, self.cost, self.constraints, self.solver)
        return {f.name: getattr(group, f.name) for group in groups for f in fields(group)}


def _check_dimension(name: str, dimension: int, plant: Plant, given: str) -> None:
    """Refuse a point or obstacle of ``dimension`` outside the arm's world."""
    world = world_dimension(plant)
    if dimension != world:
        kind = "spatial" if plant.arm.is_spatial else "planar"
        axes = "(x, y, z)" if world == 3 else "(x, y)"
        raise InvalidParameterError(
            f"{name} must be {world}-D {axes} on a {kind} arm (its world is {world}-D), got "
            f"{dimension}-D: {given}"
        )


def _torque_per_unit(plant: Plant) -> float:
    """The torque one unit of command gives [N·m per unit] (1 for a torque)."""
    actuator = plant.actuator
    if isinstance(actuator, PressureLag):
        gain = np.abs(np.asarray(actuator.static_map_parameters()[0], dtype=float))
        return float(gain.max())
    if isinstance(actuator, Tendons):  # the largest moment arm [m]
        return float(np.abs(actuator.moment_arms()).max())
    return 1.0


def _bound(value: npt.ArrayLike | None, name: str, size: int, default: np.ndarray) -> np.ndarray:
    if value is None:
        return default.copy()
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ShapeError(f"{name} must be a scalar or have shape ({size},), got {arr.shape}")
    if np.isnan(arr).any():
        raise NonFiniteError(f"{name} must not be NaN, got {arr.tolist()}")
    return arr


def _obstacle(value: Any) -> Obstacle:
    if isinstance(value, Circle | HalfPlane):
        return value
    if isinstance(value, tuple | list) and len(value) == 3 and isinstance(value[0], str):
        kind, first, second = value
        if kind in _OBSTACLE_KINDS:
            return _OBSTACLE_KINDS[kind](np.asarray(first, dtype=float), second)
    raise SoftMPCTypeError(
        "an obstacle must be a Circle, a Sphere, a HalfPlane, ('circle', (x, y), r), "
        "('sphere', (x, y, z), r) or ('half-plane', (nx, ny[, nz]), b), got "
        f"{value!r}"
    )


_OBSTACLE_KINDS: dict[str, type[Circle] | type[HalfPlane]] = {
    "circle": Circle,
    "sphere": Sphere,
    "half-plane": HalfPlane,
}
"""The obstacles' tuple forms ``(kind, centre or normal, radius or offset)`` by kind."""


def _fractions(values: Sequence[float]) -> tuple[float, ...]:
    arr = as_vector(np.asarray(values, dtype=float), "point_fractions")
    if arr.shape[0] == 0 or np.any(arr <= 0.0) or np.any(arr > 1.0):
        raise InvalidParameterError(
            f"point_fractions must hold at least one value in (0, 1], got {arr.tolist()}"
        )
    return tuple(sorted(set(arr.tolist())))
