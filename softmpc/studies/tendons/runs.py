"""Tendons: the paper's ramp through the tendon finger's cables, and the hysteresis loop.

:func:`run_tendon_study` runs the paper's ramp (eq. 50) on the study's arm driven by the
four tendons of ``models/tendon_finger.toml`` (:func:`finger_tendons`: two antagonistic
pairs at :data:`FINGER_OFFSET`, up to :data:`FINGER_TENSION_MAX`) with the capstan
friction μ of each of :data:`FRICTIONS`, with every registered controller that can drive
tendons as :func:`softmpc.controllers.plant_controller` builds it: a torque controller
through the least tensions (:class:`~softmpc.InverseActuator`), a controller tagged
``actuator`` on the tensions themselves. A controller that refuses tendons is listed with
its reason, not run. Each run is summarised by
:func:`~softmpc.studies.actuation.metrics.run_summary` (its tensions' range, the commands
at a limit and those clipped).

:func:`run_hysteresis` pulls the tip pair's +q tendon slowly up to
:data:`HYSTERESIS_TENSION` and back to 0, open loop, for each μ: with friction the arm's
curvature on the way up is less than on the way down at the same tension (eq. (T2)).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import product
from typing import Any

import numpy as np

from softmpc.controllers import plant_controller
from softmpc.errors import InvalidParameterError, SimulationDiverged, SoftMPCTypeError, SolverError
from softmpc.model.actuators.tendons import Tendons
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.references import free_space_scenario
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult
from softmpc.studies.actuation.metrics import ActuatedRun, run_summary
from softmpc.studies.actuation.runs import study_controllers
from softmpc.studies.grid import ScenarioRuns, nested, run_grid
from softmpc.studies.registry import Progress

__all__ = [
    "FINGER_OFFSET",
    "FINGER_TENSION_MAX",
    "FRICTIONS",
    "HYSTERESIS_TENSION",
    "HysteresisLoop",
    "TendonRuns",
    "finger_tendons",
    "run_hysteresis",
    "run_tendon_study",
    "tendon_controllers",
]

FRICTIONS = (0.0, 0.1, 0.3)
"""The study's capstan friction coefficients μ [-]."""

FINGER_OFFSET = 0.006
"""The tendon finger's offsets from the backbone [m] (models/tendon_finger.toml)."""

FINGER_TENSION_MAX = 20.0
"""The tendon finger's largest tension [N]."""

HYSTERESIS_TENSION = 6.0
"""The hysteresis loop's peak tension [N], reached after :data:`HYSTERESIS_RAMP` seconds."""

HYSTERESIS_RAMP = 8.0
"""The time [s] of each half of the hysteresis loop (up, then down): slow enough that the
frictionless loop is nearly closed (its width, the damping's lag, falls as 1/ramp)."""


def finger_tendons(friction: float, tau: float = 0.0) -> Tendons:
    """The tendon finger's four tendons with capstan friction μ = ``friction`` and the
    tension lag ``tau`` [s]: a pair at ±:data:`FINGER_OFFSET` through the base segment
    and a pair through both, up to :data:`FINGER_TENSION_MAX`."""
    d = FINGER_OFFSET
    offsets = [[d, 0.0], [-d, 0.0], [d, d], [-d, -d]]
    return Tendons(offsets, friction=friction, tension_max=FINGER_TENSION_MAX, tau=tau)


def _with_tendons(arm: SoftArm, tendons: Tendons) -> SoftArm:
    return SoftArm(segments=arm.segments, gravity=arm.gravity, actuator=tendons)


def tendon_controllers(
    names: Sequence[str] | None = None, arm: SoftArm = PAPER_ARM
) -> tuple[tuple[str, ...], dict[str, str]]:
    """(the registered controllers that drive the finger's tendons, name -> why each other
    one refuses them), from building each on the arm with the tendons.

    Raises:
        InvalidParameterError: an unknown name, or none.
    """
    plant = Plant(CurvatureDynamics(_with_tendons(arm, finger_tendons(0.0))))
    runnable, refused = [], {}
    for name in study_controllers(names):
        try:
            plant_controller(name, plant, dt=1e-3)
        except SoftMPCTypeError as exc:
            refused[name] = " ".join(str(exc).split())
        else:
            runnable.append(name)
    return tuple(runnable), refused


@dataclass
class TendonRuns:
    """The ramp through the finger's tendons.

    Attributes:
        frictions: the capstan coefficients μ.
        tau: the tensions' lag [s].
        scenario: the scenario.
        controllers: the controllers run.
        refused: name -> why, the controllers that refuse tendons.
        settings: t_final [s], control_dt [s], integrator, physics_dt [s].
        runs: controller -> one run per μ.
        hysteresis: the open-loop loops, one per μ (None: not run).
    """

    frictions: tuple[float, ...]
    tau: float
    scenario: str
    controllers: tuple[str, ...]
    refused: dict[str, str]
    settings: dict[str, Any]
    runs: dict[str, list[ActuatedRun]] = field(default_factory=dict)
    hysteresis: list[HysteresisLoop] | None = None

    def summaries(self) -> dict[str, list[dict[str, Any]]]:
        """controller -> :func:`run_summary` per μ (tensions within [0, tension_max])."""
        bounds = (0.0, FINGER_TENSION_MAX)
        return {
            ctrl: [run_summary(run, pressure_range=bounds) for run in runs]
            for ctrl, runs in self.runs.items()
        }


def run_tendon_study(
    frictions: Sequence[float] = FRICTIONS,
    controllers: Sequence[str] | None = None,
    *,
    tau: float = 0.0,
    scenario: str = "ramp",
    arm: SoftArm = PAPER_ARM,
    t_final: float = 3.0,
    control_dt: float = 1e-3,
    integrator: str | None = None,
    physics_dt: float | None = None,
    hysteresis: bool = True,
    runs: ScenarioRuns | None = None,
    progress: Progress | None = None,
) -> TendonRuns:
    """The scenario with every controller through the finger's tendons at every μ.

    Args:
        frictions: capstan coefficients μ, each >= 0.
        controllers: registered names (None: every registered one that drives tendons).
        tau: the tensions' lag [s], >= 0.
        scenario: a free-space key of :data:`softmpc.references.SCENARIOS`.
        arm: the arm (two segments, radius >= :data:`FINGER_OFFSET`; its own actuator is
            replaced by the tendons).
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        integrator: the plant integrator (None: the default).
        physics_dt: plant step [s] (None: the integrator's default).
        hysteresis: also run :func:`run_hysteresis` at the same μ.
        runs: the reproduction's shared runs (None: a fresh record).
        progress: called with ``"tendons/controller/mu"`` after each run.

    Returns:
        The runs (failed runs recorded, not raised).

    Raises:
        InvalidParameterError: no frictions, a negative μ, an unknown scenario or
            controller, an arm the tendons do not fit (the message names the offset).
    """
    mus = tuple(float(m) for m in frictions)
    if not mus:
        raise InvalidParameterError("the tendon study needs frictions, got none")
    free_space_scenario(scenario, "the tendon study")
    arms = [_with_tendons(arm, finger_tendons(mu, tau)) for mu in mus]  # checks μ, τ, radii
    names, refused = tendon_controllers(controllers, arm)
    if not names:
        raise InvalidParameterError(
            f"none of the controllers {sorted(refused)} drives tendons: {refused}"
        )
    settings = {
        "t_final": t_final,
        "control_dt": control_dt,
        "integrator": integrator,
        "physics_dt": physics_dt,
    }
    shared = ScenarioRuns() if runs is None else runs

    def attempt(name: str, i: int) -> tuple[SimulationResult | None, str | None]:
        try:
            return shared.run(scenario, name, arm=arms[i], **settings), None
        except (SimulationDiverged, SolverError) as exc:
            return None, f"{type(exc).__name__}: {' '.join(str(exc).split())}"

    grid = run_grid(
        product(names, range(len(mus))),
        attempt,
        label=lambda name, i: f"tendons/{name}/mu={mus[i]:g}",
        progress=progress,
    )
    done = nested(
        {
            cell: ActuatedRun(arms[cell[1]].actuator, *timed.value, timed.wall_time)  # type: ignore[arg-type]
            for cell, timed in grid.items()
        },
        1,
    )
    loops = run_hysteresis(mus, arm=arm) if hysteresis else None
    return TendonRuns(mus, float(tau), scenario, names, refused, settings, done, loops)


@dataclass(frozen=True)
class HysteresisLoop:
    """One open-loop pull of the tip pair's +q tendon, up and back down.

    Attributes:
        friction: μ.
        tension: the tendon's tension at each sample [N].
        q: the curvatures at each sample [rad], shape (samples, n).
        rising: whether the tension was rising at each sample.
    """

    friction: float
    tension: np.ndarray
    q: np.ndarray
    rising: np.ndarray

    def gap(self, tension: float) -> np.ndarray:
        """q on the way down less q on the way up at ``tension`` [N] (interpolated), per
        segment [rad]: > 0 where friction holds the arm bent."""
        up, down = self.rising, ~self.rising
        out = []
        for i in range(self.q.shape[1]):
            q_up = np.interp(tension, self.tension[up], self.q[up, i])
            order = np.argsort(self.tension[down])
            q_down = np.interp(tension, self.tension[down][order], self.q[down][order, i])
            out.append(q_down - q_up)
        return np.array(out)


def run_hysteresis(
    frictions: Sequence[float] = FRICTIONS,
    *,
    arm: SoftArm = PAPER_ARM,
    peak: float = HYSTERESIS_TENSION,
    ramp: float = HYSTERESIS_RAMP,
) -> list[HysteresisLoop]:
    """The finger's tip tendon (both segments, +q) pulled from 0 to ``peak`` [N] over
    ``ramp`` [s] and back to 0 over ``ramp``, the others slack, for each μ: the arm's
    curvatures against the tension. The arm lags a moving tension by its damping, so
    even the frictionless loop has a width, proportional to 1/ramp; friction's is the
    part that does not shrink with a slower pull."""

    def command(t: float) -> np.ndarray:
        level = peak * (t / ramp if t <= ramp else max(0.0, 2.0 - t / ramp))
        return np.array([0.0, 0.0, level, 0.0])

    class OpenLoop:
        def reset(self) -> None:
            return None

        def __call__(self, t: float, q: Any, dq: Any, reference: Any) -> np.ndarray:
            return command(t)

    loops = []
    straight = np.zeros(arm.n_coordinates)
    for mu in frictions:
        plant = Plant(CurvatureDynamics(_with_tendons(arm, finger_tendons(float(mu)))))
        result = simulate(plant, OpenLoop(), lambda _t: straight, t_final=2.0 * ramp)
        tension = np.array([command(float(t))[2] for t in result.t])
        loops.append(HysteresisLoop(float(mu), tension, result.q.copy(), result.t <= ramp))
    return loops
