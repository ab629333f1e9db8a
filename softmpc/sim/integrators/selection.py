"""Which integrator :func:`softmpc.simulate` uses when none is named.

exprb43 integrates the plant's linearisation exactly, so its step is set by accuracy, not
by the plant's fastest mode: at one substep per 1 ms period it is both faster and more
accurate than DP5 on the paper's arm (docs/performance.md), and it stays usable for stiffer
arms, where DP5's stable step shrinks with the fastest time constant.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softmpc.errors import InvalidParameterError
from softmpc.model.backends import backend_status
from softmpc.model.linearisation import fastest_time_constant
from softmpc.model.plant import Plant, as_plant
from softmpc.sim.integrators.dp5 import default_physics_step, max_stable_step

__all__ = [
    "DEFAULT_INTEGRATOR",
    "MAX_CONDITION",
    "check_integrable",
    "default_integrator",
    "integration_summary",
]

DEFAULT_INTEGRATOR = "exprb43"
"""The integrator of ``simulate(..., integrator=None)``."""


MAX_CONDITION = 1e12
"""The largest condition number of M(q0) a simulation accepts: above it, solving
M q̈ = τ − h loses more than 12 of float64's 16 digits, and no integrator can hold an error
tolerance of 1e-8 rad on the result."""


def check_integrable(plant: Plant, q0: np.ndarray) -> None:
    """Refuse up front a plant whose mass matrix is too ill-conditioned to integrate.

    Raises:
        InvalidParameterError: cond(M(q0)) > :data:`MAX_CONDITION` (the message gives the
            condition number, the fastest time constant and the remedy), or M(q0) is not
            finite.
    """
    condition = _condition(plant, q0)
    if not condition <= MAX_CONDITION:
        raise InvalidParameterError(
            f"the arm's mass matrix M(q0) has condition number {condition:.3g}, expected <= "
            f"{MAX_CONDITION:g}: its lightest mode ({_lightest_mode(plant, q0)}) cannot be "
            "integrated in double precision. Remedy: give the segments rotational inertia "
            "(inertia, [kg·m²], in the arm file) or use fewer, longer segments"
        )


def _condition(plant: Plant, q0: np.ndarray) -> float:
    """cond(M(q0)).

    Raises:
        InvalidParameterError: M(q0) is not finite (masses, inertias or lengths whose
            products overflow double precision).
    """
    M = plant.dynamics.mass_matrix(q0)
    if not np.isfinite(M).all():
        raise InvalidParameterError(
            "the arm's mass matrix M(q0) is not finite: its segments' masses, inertias and "
            "lengths overflow double precision. Remedy: SI units (kg, kg·m², m) of a soft arm"
        )
    return float(np.linalg.cond(M))


def _lightest_mode(plant: Plant, q0: np.ndarray) -> str:
    """The fastest mode's time constant as text, or why it has none (M singular)."""
    try:
        return f"time constant {fastest_time_constant(plant.dynamics, q0):.3g} s"
    except np.linalg.LinAlgError:
        return "too fast to resolve: M(q0) is singular in double precision"


def default_integrator(plant: Plant, control_dt: float, q0: np.ndarray) -> str:
    """The name of the integrator to use for this plant (module docstring)."""
    del plant, control_dt, q0
    return DEFAULT_INTEGRATOR


def integration_summary(plant: object, control_dt: float = 1e-3) -> dict[str, Any]:
    """How :func:`softmpc.simulate` will evaluate and integrate this plant (``softmpc info``).

    Raises:
        InvalidParameterError: M(0) is not finite.

    Returns:
        ``mass_matrix_condition`` (cond(M(0))) and ``integrable`` (whether it is within
        :data:`MAX_CONDITION`), ``backend`` and ``backend_reason`` (which dynamics backend
        runs and why),
        ``fastest_time_constant`` [s] and ``dp5_stable_step`` [s] at q = 0, ``dp5_step``
        (DP5's default step [s]) (these three None for a plant that is not integrable:
        its modes cannot be resolved), ``integrator`` and ``integrator_reason`` (the
        default).
    """
    the_plant = as_plant(plant)
    q0 = np.zeros(the_plant.n)
    available, reason = backend_status()
    name = the_plant.dynamics.backend.name
    if name == "numpy" and available:
        reason = "chosen with backend='numpy'"
    condition = _condition(the_plant, q0)
    integrable = condition <= MAX_CONDITION
    return {
        "mass_matrix_condition": condition,
        "integrable": integrable,
        "backend": name,
        "backend_reason": reason,
        "fastest_time_constant": (
            fastest_time_constant(the_plant.dynamics, q0) if integrable else None
        ),
        "dp5_stable_step": max_stable_step(the_plant, q0) if integrable else None,
        "dp5_step": default_physics_step(the_plant, control_dt, q0) if integrable else None,
        "integrator": default_integrator(the_plant, control_dt, q0),
        "integrator_reason": "exact on the linearised plant, error-controlled substeps",
    }
