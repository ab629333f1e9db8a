"""The bench's closed-loop runs: the paper's 3 s MPC ramp through :func:`softmpc.simulate`.

The scenario is the paper's ramp (eq. (50)) tracked by :class:`AnalyticMPC` at the paper's
settings on the paper's arm, at a 1 ms control period. It is timed as a real-time factor
(simulated seconds per wall second) with the integrator :func:`softmpc.simulate` uses when
none is named, and with the paper's fixed-step DP5 (``integrator="dp5"``, what ``softmpc
reproduce`` runs). A run's accuracy is the largest distance of its tip from the tip of a
converged reference run over the whole run: DP5 at :data:`REFINEMENT` times finer than
DP5's default step, which is also the convergence check of DP5 itself.

The pneumatic ramp (:func:`pneumatic_ramp`) is the same ramp and MPC on the pneumatic
finger (:data:`PNEUMATIC_ARM`, ``models/pneumatic_finger.toml``): the MPC's torques become
pressure commands through :class:`InverseActuator`, and the plant's state holds the
chambers' pressures, as ``softmpc run --arm models/pneumatic_finger.toml --scenario ramp
--controller mpc`` runs it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from softmpc.bench.settings import BenchSettings
from softmpc.bench.timing import time_runs
from softmpc.controllers.analytic_mpc import AnalyticMPC
from softmpc.controllers.base import Reference
from softmpc.controllers.inverse_actuator import InverseActuator
from softmpc.controllers.pid import PID
from softmpc.model.actuators import PressureLag, Tendons
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.references import paper_ramp
from softmpc.sim.integrators.dp5 import default_physics_step
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult

__all__ = [
    "CONTROL_DT",
    "PNEUMATIC_ARM",
    "REFINEMENT",
    "TENDON_ARM",
    "bench_compiled_loop",
    "bench_pneumatic",
    "bench_ramp",
    "bench_reference",
    "pneumatic_ramp",
    "ramp",
    "ramp_state",
    "tip_distance",
]

CONTROL_DT = 1e-3
"""The control period of every bench scenario [s] (the paper's)."""

REFINEMENT = 4
"""The reference run's DP5 step is DP5's default step divided by this (1/32 ms for the
paper's arm)."""

WARM_UP_TIME = 0.01
"""Simulated time of the untimed run before a timed scenario [s]."""

PNEUMATIC_ARM = SoftArm(
    segments=PAPER_ARM.segments,
    gravity=PAPER_ARM.gravity,
    actuator=PressureLag(gain=1e-6, p_min=0.0, p_max=150e3, tau_up=0.03, tau_down=0.05),
)
"""The pneumatic finger of ``models/pneumatic_finger.toml``: the paper's arm with one
one-sided chamber per segment (tests/bench/test_bench.py checks that the two are equal)."""

TENDON_ARM = SoftArm(
    segments=tuple(dataclasses.replace(s, radius=0.008) for s in PAPER_ARM.segments),
    gravity=PAPER_ARM.gravity,
    actuator=Tendons(
        [[0.006, 0.0], [-0.006, 0.0], [0.006, 0.006], [-0.006, -0.006]],
        friction=(0.1, 0.1, 0.1, 0.1),
        tension_max=(20.0, 20.0, 20.0, 20.0),
    ),
)
"""The tendon finger of ``models/tendon_finger.toml``: the paper's arm with two antagonistic
pairs of tendons at 6 mm, μ = 0.1 (tests/bench/test_bench.py checks that the two are
equal)."""


def ramp(
    dyn: CurvatureDynamics,
    t_final: float,
    integrator: str | None = None,
    physics_dt: float | None = None,
    *,
    controller: str = "mpc",
    compiled: bool = True,
    reference: Reference = paper_ramp,
) -> SimulationResult:
    """The paper's ramp (eq. (50)) from rest, with the MPC at its paper settings.

    Args:
        dyn: the plant's dynamics (the MPC's model is the same).
        t_final: simulated time [s], a whole number of control periods.
        integrator: :func:`softmpc.simulate`'s option (None: its default).
        physics_dt: the integrator's step [s] (None: its default).
        controller: ``"mpc"`` (the paper's MPC) or ``"pid"`` (Table II's PID).
        compiled: the controller's ``compiled`` switch (False: its NumPy step, called from
            the Python loop each period).
        reference: the reference tracked (default eq. (50); a spatial arm's:
            :func:`softmpc.bench.spatial.spatial_ramp`).
    """
    law = (
        AnalyticMPC(dyn, dt=CONTROL_DT, compiled=compiled)
        if controller == "mpc"
        else PID(dt=CONTROL_DT, compiled=compiled)
    )
    return simulate(
        dyn,
        law,
        reference,
        t_final,
        control_dt=CONTROL_DT,
        integrator=integrator,
        physics_dt=physics_dt,
    )


def pneumatic_ramp(
    t_final: float,
    backend: str = "auto",
    integrator: str | None = None,
    physics_dt: float | None = None,
    arm: SoftArm = PNEUMATIC_ARM,
) -> SimulationResult:
    """The paper's ramp on an actuated arm (default :data:`PNEUMATIC_ARM`), the MPC
    through the inverse static map.

    Args:
        t_final: simulated time [s], a whole number of control periods.
        backend: :class:`CurvatureDynamics`' backend (``"auto"``, ``"compiled"``,
            ``"numpy"``); the MPC's model and the plant share it.
        integrator: :func:`softmpc.simulate`'s option (None: its default).
        physics_dt: the integrator's step [s] (None: its default).
        arm: the arm and its actuator (:data:`TENDON_ARM`: the tendon ramp).
    """
    dyn = CurvatureDynamics(arm, backend=backend)
    plant = Plant(dyn)
    controller = InverseActuator(AnalyticMPC(dyn, dt=CONTROL_DT), plant)
    return simulate(
        plant,
        controller,
        paper_ramp,
        t_final,
        control_dt=CONTROL_DT,
        integrator=integrator,
        physics_dt=physics_dt,
    )


def ramp_state(dyn: CurvatureDynamics, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The state of the default ramp run at time t and the torque the MPC holds from t.

    Args:
        dyn: the plant's dynamics.
        t: a time on the ramp [s], a whole number of control periods.

    Returns:
        (q [rad], q̇ [rad/s], τ [N·m]), each of shape (n,).
    """
    result = ramp(dyn, t + CONTROL_DT)
    return result.q[-2].copy(), result.dq[-2].copy(), result.tau[-2].copy()


def tip_distance(tip: np.ndarray, reference_tip: np.ndarray) -> float:
    """The largest distance between two recorded tip paths, each (N+1, 2) [m] ((N+1, 3) for
    a spatial arm), in [m]."""
    return float(np.max(np.linalg.norm(tip - reference_tip, axis=1)))


def bench_reference(
    settings: BenchSettings,
    dyn: CurvatureDynamics | None = None,
    reference: Reference = paper_ramp,
) -> tuple[dict[str, Any], np.ndarray]:
    """The converged reference run of :func:`ramp`: DP5 at its default step /
    :data:`REFINEMENT`.

    Args:
        settings: the ramp's length.
        dyn: the plant's dynamics (default: the paper's arm).
        reference: the reference tracked (default eq. (50)).

    Returns:
        (``{"integrator", "physics_dt_s", "t_final_s", "wall_s"}``, its tip path (N+1, 2)
        [m], (N+1, 3) for a spatial arm).
    """
    dyn = CurvatureDynamics(PAPER_ARM) if dyn is None else dyn
    step = default_physics_step(dyn, CONTROL_DT) / REFINEMENT
    timing, result = time_runs(
        lambda: ramp(dyn, settings.scenario_time, "dp5", step, reference=reference),
        1,
    )
    figures = {
        "integrator": result.integrator,
        "physics_dt_s": result.physics_dt,
        "t_final_s": settings.scenario_time,
        "wall_s": timing["wall_s"],
    }
    return figures, result.tip


def bench_ramp(
    settings: BenchSettings,
    reference_tip: np.ndarray | None,
    integrator: str | None = None,
    backend: str = "auto",
) -> dict[str, Any]:
    """The ramp's real-time factor (median of the timed runs) and its accuracy.

    Args:
        settings: the ramp's length and number of timed runs (``scenario_repeats``; one run
            on the NumPy backend).
        reference_tip: the reference run's tip path (:func:`bench_reference`), or None to
            skip the accuracy.
        integrator: :func:`softmpc.simulate`'s option (None: its default).
        backend: :class:`CurvatureDynamics`' backend (``"auto"``, ``"compiled"``,
            ``"numpy"``).

    Returns:
        ``t_final_s``, ``wall_s`` (median), ``wall_runs_s``, ``cpu_s``, ``real_time_factor``
        and ``real_time_factor_cpu`` (simulated s per wall or CPU s), ``integrator``,
        ``physics_dt_s`` (exprb43: its coarsest substep), ``backend``,
        ``controller_time_median_s``, ``controller_time_total_s``, ``controller_share``
        (of the last run's wall time) and, with a reference, ``tip_distance_to_reference_m``.
    """
    dyn = CurvatureDynamics(PAPER_ARM, backend=backend)
    return _timed_run(
        settings,
        lambda t_final: ramp(dyn, t_final, integrator),
        dyn.backend.name,
        reference_tip,
    )


def _timed_run(
    settings: BenchSettings,
    run: Callable[[float], SimulationResult],
    backend: str,
    reference_tip: np.ndarray | None,
) -> dict[str, Any]:
    """:func:`bench_ramp`'s figures of ``run(t_final)`` on ``backend`` (its Returns)."""
    repeats = 1 if backend == "numpy" else settings.scenario_repeats
    run(WARM_UP_TIME)
    timing, result = time_runs(lambda: run(settings.scenario_time), repeats)
    figures: dict[str, Any] = {
        "t_final_s": settings.scenario_time,
        **timing,
        "real_time_factor": settings.scenario_time / timing["wall_s"],
        "real_time_factor_cpu": settings.scenario_time / timing["cpu_s"],
        "integrator": result.integrator,
        "physics_dt_s": result.physics_dt,
        "backend": backend,
        "controller_time_median_s": float(np.median(result.controller_time)),
        "controller_time_total_s": float(np.sum(result.controller_time)),
        "controller_share": float(np.sum(result.controller_time)) / timing["wall_runs_s"][-1],
    }
    if reference_tip is not None:
        figures["tip_distance_to_reference_m"] = tip_distance(result.tip, reference_tip)
    return figures


def bench_compiled_loop(settings: BenchSettings) -> dict[str, Any]:
    """The default ramp with the MPC and with the PID, each run by the compiled loop (the
    controller's compiled law, :mod:`softmpc.sim.compiled_loop`) and with the controller's
    NumPy step called from the Python loop (``compiled=False``), in turn, in one process.

    Returns:
        ``mpc`` and ``pid``: ``compiled`` and ``python`` (:func:`bench_ramp`'s figures
        without the accuracy) and ``speedup`` (ratio of the real-time factors).
    """
    dyn = CurvatureDynamics(PAPER_ARM)
    figures: dict[str, Any] = {}
    for controller in ("mpc", "pid"):
        runs: dict[str, Any] = {}
        for name, compiled in (("compiled", True), ("python", False)):

            def run(t_final: float, law: str = controller, c: bool = compiled) -> SimulationResult:
                return ramp(dyn, t_final, controller=law, compiled=c)

            runs[name] = _timed_run(settings, run, dyn.backend.name, None)
        runs["speedup"] = runs["compiled"]["real_time_factor"] / runs["python"]["real_time_factor"]
        figures[controller] = runs
    return figures


def bench_pneumatic(settings: BenchSettings, arm: SoftArm = PNEUMATIC_ARM) -> dict[str, Any]:
    """The pneumatic ramp (:func:`pneumatic_ramp`, on ``arm``: :data:`TENDON_ARM` for the
    tendon ramp) with the default integrator, timed on the compiled backend and (one run)
    on the NumPy backend, with its accuracy against DP5 at DP5's default step /
    :data:`REFINEMENT` on the compiled backend.

    Returns:
        ``reference`` (``integrator``, ``physics_dt_s``, ``wall_s``), ``compiled`` and
        ``numpy`` (:func:`bench_ramp`'s figures, the accuracy for both),
        ``numpy_over_compiled`` (ratio of wall times) and ``tip_distance_numpy_m`` (between
        the two backends' runs [m]).
    """
    step = default_physics_step(CurvatureDynamics(arm), CONTROL_DT) / REFINEMENT
    timing, reference = time_runs(
        lambda: pneumatic_ramp(settings.scenario_time, integrator="dp5", physics_dt=step, arm=arm),
        1,
    )
    runs: dict[str, Any] = {}
    tips: dict[str, np.ndarray] = {}
    for backend in ("compiled", "numpy"):

        def run(t_final: float, backend: str = backend) -> SimulationResult:
            result = pneumatic_ramp(t_final, backend=backend, arm=arm)
            tips[backend] = result.tip
            return result

        runs[backend] = _timed_run(settings, run, backend, reference.tip)
    return {
        "reference": {
            "integrator": reference.integrator,
            "physics_dt_s": reference.physics_dt,
            "wall_s": timing["wall_s"],
        },
        **runs,
        "numpy_over_compiled": runs["numpy"]["wall_s"] / runs["compiled"]["wall_s"],
        "tip_distance_numpy_m": tip_distance(tips["numpy"], tips["compiled"]),
    }
