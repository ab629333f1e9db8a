"""The compiled backend: the C++ core (``_dynamics_core.cpp``) behind the backend seam.

The core's one adapter. One C++ call evaluates the layout's mapping, Pinocchio's C++
``crba`` and ``rnea``, the pull-back and the solve; the core also advances the plant over
whole control periods (DP5 or exprb43 substeps), with the ideal torque or an actuator the
core knows (:func:`core_actuator`), which the integrators in :mod:`softmpc.sim.integrators`
use as their fast path, evaluates a planar arm's contacts with fixed primitives inside that
plant (:func:`core_contacts`), performs whole updates of the EKF for the ideal torque input
(:func:`core_ekf`), steps the control laws of the paper's MPC, the PID and computed torque
(:func:`core_law`, the controllers' fast path) and runs :func:`softmpc.simulate`'s loop of
such a law on the ideal-torque plant (:func:`run_closed_loop`). The C++ side rebuilds the
rigid robot joint by joint from the Pinocchio model it is given and maps q to its joints by
the same coordinate layout (rigid joints first, then each segment by its kind), so both
backends evaluate the same model.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from softmpc.errors import SoftMPCTypeError
from softmpc.model import _dynamics_core
from softmpc.model.backends.base import PeriodStatus
from softmpc.model.contact.body import ArmContactModel, PlanarArmBody
from softmpc.model.contact.shapes import Box, Cylinder, Primitive, Sphere, placement
from softmpc.model.half_sinc import SERIES_THRESHOLD, series_coefficients
from softmpc.model.layout import CoordinateLayout
from softmpc.model.spatial.half_angle import SQUARE_SERIES_THRESHOLD

__all__ = [
    "CompiledBackend",
    "EkfStatus",
    "LawStatus",
    "LoopStatus",
    "core_actuator",
    "core_contacts",
    "core_ekf",
    "core_law",
    "core_viscoelastic",
    "joint_specs",
    "run_closed_loop",
    "run_closed_loops",
]

if (
    _dynamics_core.OK,
    _dynamics_core.OUT_OF_RANGE,
    _dynamics_core.NOT_POSITIVE_DEFINITE,
    _dynamics_core.ABOVE_TOLERANCE,
) != (
    PeriodStatus.OK,
    PeriodStatus.OUT_OF_RANGE,
    PeriodStatus.NOT_POSITIVE_DEFINITE,
    PeriodStatus.ABOVE_TOLERANCE,
):  # pragma: no cover - a build of the core out of step with this module
    raise ImportError("softmpc's compiled core is out of step with softmpc.model.backends")


class EkfStatus:
    """The status codes of the core's EKF update (``_core/ekf.hpp``)."""

    OK = 0
    INPUT = _dynamics_core.EKF_INPUT  # the sample or the command is not finite
    MODEL = _dynamics_core.EKF_MODEL  # M(q) not positive definite at the estimate
    NOT_FINITE = _dynamics_core.EKF_NOT_FINITE  # the rate or its Jacobian is not finite
    INNOVATION = _dynamics_core.EKF_INNOVATION  # S not positive definite
    DIVERGED = _dynamics_core.EKF_DIVERGED  # the corrected estimate is not finite


class LawStatus:
    """The status codes of a control law's step (``_core/controllers.hpp``)."""

    OK = 0
    NOT_POSITIVE_DEFINITE = 1  # M(q) or the MPC's Hessian P' is not positive definite
    NOT_FINITE = 2  # τ or the objective is not finite


class LoopStatus:
    """The status codes of :func:`run_closed_loop` (``_core/closed_loop.hpp``)."""

    OK = _dynamics_core.LOOP_OK
    LAW = _dynamics_core.LOOP_LAW  # a law's step failed
    INTEGRATOR = _dynamics_core.LOOP_INTEGRATOR  # the period integrator failed
    THREW = _dynamics_core.LOOP_THREW  # the loop threw (e.g. out of memory)


def joint_specs(model: Any) -> list[tuple[Any, ...]]:
    """Each joint of the Pinocchio model as (type, axis, parent, R, p, mass, lever, inertia)."""
    joints = []
    for i in range(1, model.njoints):
        joint = model.joints[i].extract()
        placement, inertia = model.jointPlacements[i], model.inertias[i]
        joints.append(
            (
                model.joints[i].shortname(),
                np.asarray(getattr(joint, "axis", np.zeros(3)), dtype=float),
                int(model.parents[i]),
                placement.rotation,
                placement.translation,
                float(inertia.mass),
                inertia.lever,
                inertia.inertia,
            )
        )
    return joints


class CompiledBackend:
    """M, h, q̈ and its derivatives of a model in one C++ call each.

    Args:
        model: the Pinocchio model (the rigid joints, then each arm's chain).
        layout: its coordinate layout (stiffness K and damping D per coordinate too).

    Attributes:
        core: the C++ object; its period integrators are used by the integrators' fast
            paths.

    Raises:
        ValueError: the model does not have the joints the layout says (one-coordinate
            revolute or prismatic joints, four per planar and eight per spatial segment).
    """

    name = "compiled"

    def __init__(self, model: Any, layout: CoordinateLayout) -> None:
        s_series, ds_series, d2s_series = series_coefficients()
        kinds, coordinates, lengths = layout.core_segments()
        self.core = _dynamics_core.DynamicsCore(
            joint_specs(model),
            np.asarray(model.gravity.linear, dtype=float),
            layout.n_rigid,
            kinds,
            coordinates,
            lengths,
            layout.stiffness,
            layout.damping,
            s_series,
            ds_series,
            d2s_series,
            SERIES_THRESHOLD,
            SQUARE_SERIES_THRESHOLD,
        )

    def mass_matrix_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M(q) [kg·m²] and h(q, q̇) [N·m] (eq. (2))."""
        M, h = self.core.mass_matrix_and_bias(q, dq)
        return M, h

    def forward(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, f_ext: np.ndarray | None = None
    ) -> np.ndarray:
        """q̈ = M⁻¹ (τ + J_tipᵀ f_ext − h) [rad/s²] (eq. (3))."""
        try:
            return self.core.forward(q, dq, tau, f_ext)
        except ValueError as exc:  # the core's Cholesky failed
            raise np.linalg.LinAlgError(str(exc)) from exc

    def forward_derivatives(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q̈ [rad/s²] and ∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ (:mod:`softmpc.model.derivatives`)."""
        try:
            ddq, d_q, d_dq, d_tau = self.core.forward_derivatives(q, dq, tau)
        except ValueError as exc:  # the core's Cholesky failed
            raise np.linalg.LinAlgError(str(exc)) from exc
        return ddq, d_q, d_dq, d_tau


def core_actuator(kind: str, n: int, parameters: Sequence[np.ndarray]) -> Any:
    """The compiled core's actuator (``_dynamics_core.Actuator``) for the period integrators.

    Args:
        kind: ``"ideal_torque"`` (the core's plant without an actuator, u = τ),
            ``"pressure_lag"``, ``"pressure_source"``, ``"valve_chamber"`` or ``"tendons"``.
        n: number of coordinates it drives (the arm's, after the rigid joints).
        parameters: the actuator's parameter arrays, as its ``core_parameters()`` gives them.

    Returns:
        The core's actuator, or None for ``"ideal_torque"`` (the core's plant without one).

    Raises:
        ValueError: an unknown kind, or arrays of the wrong number or size.
    """
    if kind == "ideal_torque":
        return None
    return _dynamics_core.Actuator(kind, n, [np.asarray(a, dtype=float) for a in parameters])


def core_viscoelastic(branches: Any) -> Any:
    """The compiled core's Maxwell branches (``_dynamics_core.Viscoelastic``) of a
    :class:`~softmpc.model.viscoelastic.Viscoelasticity`, for the period integrators."""
    coordinates, stiffness, time_constant = branches.core_parameters()
    return _dynamics_core.Viscoelastic(
        [int(c) for c in coordinates],
        np.asarray(stiffness, dtype=float),
        np.asarray(time_constant, dtype=float),
    )


def _core_primitive(item: Primitive) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, tuple]:
    """A fixed primitive as the core's Contacts take it: (kind, position (3,), rotation
    (3, 3), dimensions (3,) [m], (stiffness, damping, friction, slip_velocity))."""
    position, rotation = placement(item)
    if isinstance(item, Sphere):
        kind, dimensions = "sphere", (item.radius, 0.0, 0.0)
    elif isinstance(item, Cylinder):
        length = np.inf if item.length is None else item.length
        kind, dimensions = "cylinder", (item.radius, length, 0.0)
    elif isinstance(item, Box):
        kind, dimensions = "box", item.half_extents
    else:
        kind, dimensions = "plane", (0.0, 0.0, 0.0)
    return (
        kind,
        np.asarray(position, dtype=float),
        np.asarray(rotation, dtype=float),
        np.asarray(dimensions, dtype=float),
        item.contact_parameters,
    )


def core_contacts(model: ArmContactModel) -> Any | None:
    """The compiled core's contacts (``_dynamics_core.Contacts``) of a planar arm alone with
    fixed primitives, for the period integrators (``advance_dp5``, ``advance_exprb43``).

    The core evaluates the same pairs, search, contact points, Jacobians and force law as
    ``model`` (docs/contact.md, eqs. (G1)-(G3), (C1)-(C4)) for its environment fixed where
    it is (no placements).

    Args:
        model: the arm's contacts with the environment's primitives.

    Returns:
        The core's Contacts, or None for a body the core does not cover (any but a planar
        arm's :class:`~softmpc.model.contact.body.PlanarArmBody`).

    Raises:
        SoftMPCTypeError: ``model`` is not an ArmContactModel.
    """
    if not isinstance(model, ArmContactModel):
        raise SoftMPCTypeError(f"model must be an ArmContactModel, got {type(model).__name__}")
    body = model.body
    if not isinstance(body, PlanarArmBody):
        return None
    s_series, ds_series, d2s_series = series_coefficients()
    return _dynamics_core.Contacts(
        np.asarray(body.arm.lengths, dtype=float),
        np.array([segment.radius for segment in body.arm.segments], dtype=float),
        [_core_primitive(item) for item in model.environment],
        s_series,
        ds_series,
        d2s_series,
        SERIES_THRESHOLD,
    )


def core_ekf(core: Any, **arrays: Any) -> Any:
    """The compiled core's EKF update (``_dynamics_core.IdealTorqueEkf``) on ``core``'s
    dynamics, for :class:`~softmpc.estimators.ekf.ExtendedKalmanFilter`'s fast path.

    Args:
        core: the backend's :attr:`CompiledBackend.core`.
        arrays: ``dt``, ``scale``, ``half_qc``, ``measurement``, ``stiffness``, ``damping``,
            ``offset``, ``initial``, ``lower``, ``upper`` (``_core/ekf.hpp``).
    """
    return _dynamics_core.IdealTorqueEkf(core, **arrays)


def core_law(kind: str, core: Any, **arrays: Any) -> Any:
    """A control law of the compiled core (``_core/controllers.hpp``) for a controller's
    fast path and :func:`run_closed_loop`.

    Args:
        kind: ``"mpc"`` (``_dynamics_core.AnalyticMpcLaw``), ``"pid"`` (``PidLaw``) or
            ``"computed_torque"`` (``ComputedTorqueLaw``).
        core: the core evaluating the law's model, :attr:`CompiledBackend.core` (None for
            the PID, which has no model).
        arrays: the law's constants, as its class in ``_dynamics_core.cpp`` names them.

    Raises:
        ValueError: an unknown kind.
    """
    if kind == "pid":
        return _dynamics_core.PidLaw(**arrays)
    if kind == "mpc":
        return _dynamics_core.AnalyticMpcLaw(core, **arrays)
    if kind == "computed_torque":
        return _dynamics_core.ComputedTorqueLaw(core, **arrays)
    raise ValueError(f"unknown control law {kind!r}")


run_closed_loop = _dynamics_core.run_closed_loop
"""simulate's loop of a control law on a core's ideal-torque plant (``_core/closed_loop.hpp``):
``run_closed_loop(core, law, x, k0, k1, references, q, dq, z, u, controller_time,
objective, every, exprb43, dt, coarse_substeps, substeps, tolerance, max_substeps, q_bound,
dq_bound, viscoelastic) -> (status, detail, period, substeps, applied, last_x,
last_objective)``."""

run_closed_loops = _dynamics_core.run_closed_loops
"""B such loops at once (``_core/closed_loop.hpp``'s ``run_loops``): ``run_closed_loops(loops,
threads) -> [run_closed_loop's result per loop]``, each loop a tuple of
:func:`run_closed_loop`'s 22 arguments with a core and a law of its own, split across
``threads`` threads (0: the hardware's) with the GIL released; a loop that fails leaves
the others to finish."""
