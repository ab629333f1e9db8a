"""Pressure actuation: the paper's scenarios through lagging chambers and through valves.

:func:`run_lag_study` runs the paper's ramp (eq. 50) and sine (eq. 52) on the paper's arm
driven by the pressure chambers of ``models/pneumatic_finger.toml`` (:data:`FINGER_GAIN`,
0 to :data:`FINGER_P_MAX`) with equal inflation and deflation time constants
T_up = T_down = T for each T of :data:`LAGS` (T = 0: the ideal pressure source), with
every registered controller as :func:`softmpc.controllers.plant_controller` builds it: a
torque controller through the inverse static map, a controller tagged ``actuator`` on the
plant. :func:`run_valve_study` runs the ramp through valves and chambers
(:class:`~softmpc.model.actuators.ValveChamber`) with a pressure loop, over the supply
pressures :data:`SUPPLIES` and the valve conductances :data:`CONDUCTANCES`.

Each run is summarised by :func:`~softmpc.studies.actuation.metrics.run_summary`: RMS
curvature error, final tip error, the chamber pressures' range, the fraction of control
periods with a command at a limit, whether the run is stable
(:func:`~softmpc.studies.actuation.metrics.is_stable`) and its wall time. A run that
diverges (:class:`~softmpc.errors.SimulationDiverged`) or whose controller's solver fails
is recorded as unstable, with the error's message, not raised.
:mod:`softmpc.studies.actuation.report` turns the runs into the ``actuation`` key of
``softmpc reproduce``'s ``metrics.json``, a Markdown section and figures
(docs/actuation.md).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from itertools import product
from typing import Any

import numpy as np

from softmpc.controllers import CONTROLLERS
from softmpc.controllers.pressure_loop import LOOP_GAIN, equivalent_lag
from softmpc.errors import InvalidParameterError, SimulationDiverged, SolverError
from softmpc.model.actuators import Actuator, PressureLag, ValveChamber
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.references import FREE_SPACE_SCENARIOS, free_space_scenario
from softmpc.sim.result import SimulationResult
from softmpc.studies.actuation.metrics import ActuatedRun, run_summary
from softmpc.studies.grid import ScenarioRuns, nested, run_grid
from softmpc.studies.registry import Progress

__all__ = [
    "CONDUCTANCES",
    "FINGER_GAIN",
    "FINGER_P_MAX",
    "LAGS",
    "LAG_SCENARIOS",
    "PRESETS",
    "STUDY_INTEGRATOR",
    "SUPPLIES",
    "VALVE_CONTROLLERS",
    "ActuationRuns",
    "LagRuns",
    "ValveRuns",
    "finger_chambers",
    "finger_valves",
    "preset_runs",
    "run_actuation_study",
    "run_lag_study",
    "run_valve_study",
    "study_controllers",
]

FINGER_GAIN = 1e-6
"""The finger chambers' torque per pressure g [N·m/Pa] (models/pneumatic_finger.toml)."""

FINGER_P_MAX = 150e3
"""The finger chambers' highest pressure [Pa] (gauge; p_min = 0, one-sided)."""

LAGS = (0.0, 0.005, 0.01, 0.02, 0.05)
"""The lag study's time constants T = T_up = T_down [s]."""

LAG_SCENARIOS = ("ramp", "sine")
"""The lag study's scenarios, keys of :data:`softmpc.references.SCENARIOS`."""

SUPPLIES = (150e3, 250e3, 400e3)
"""The valve study's supply pressures [Pa] (gauge)."""

CONDUCTANCES = (0.5e-9, 1e-9, 2e-9)
"""The valve study's sonic conductances C [m³/(s·Pa)]."""

VALVE_CONTROLLERS = ("mpc", "computed-torque", "actuator-mpc")
"""The valve study's controllers (those registered): the paper's MPC and ComputedTorque
(the torque controller that stays stable through the lag study's chambers) through the
inverse map of the loop's equivalent lag, and the actuator-aware MPC."""

STUDY_INTEGRATOR = "dp5"
"""The plant integrator of every run: the paper's fixed-step DP5 (its NumPy path, the one
actuated plants take; docs/actuation.md gives its cost against exprb43's)."""

# ---- the actuators ------------------------------------------------------------------------


def finger_chambers(lag: float, chambers: PressureLag | None = None) -> PressureLag:
    """The finger's chambers with T_up = T_down = ``lag`` [s] (0: an ideal pressure source).

    Args:
        lag: the time constant [s], >= 0.
        chambers: the chambers to retime (None: :data:`FINGER_GAIN`, 0 to
            :data:`FINGER_P_MAX`).
    """
    base = (
        PressureLag(gain=FINGER_GAIN, p_min=0.0, p_max=FINGER_P_MAX)
        if chambers is None
        else chambers
    )
    return replace(base, tau_up=lag, tau_down=lag, n=0)


def finger_valves(supply: float, conductance: float) -> ValveChamber:
    """The finger's chambers behind valves: :data:`FINGER_GAIN`, the given supply [Pa, gauge]
    and conductance [m³/(s·Pa)], :class:`ValveChamber`'s defaults otherwise."""
    return ValveChamber(gain=FINGER_GAIN, conductance=conductance, supply_pressure=supply)


def _with_actuator(arm: SoftArm, actuator: Actuator) -> SoftArm:
    return SoftArm(segments=arm.segments, gravity=arm.gravity, actuator=actuator)


def _actuator(arm: SoftArm) -> Actuator:
    """The arm's actuator, sized (the study's arms all carry one)."""
    if arm.actuator is None:
        raise InvalidParameterError("the study's arms carry an actuator, got none")
    return arm.actuator


def study_controllers(names: Sequence[str] | None = None) -> tuple[str, ...]:
    """The registered controllers to run (None: every registered one).

    Raises:
        InvalidParameterError: an unknown name, or none.
    """
    chosen = tuple(CONTROLLERS) if names is None else tuple(names)
    for name in chosen:
        CONTROLLERS[name]  # an unknown name fails before any run
    if not chosen:
        raise InvalidParameterError("the study needs at least one controller, got none")
    return chosen


# ---- one run --------------------------------------------------------------------------------


Attempt = tuple[SimulationResult | None, str | None]
"""A run and None, or None and the failure's type and message."""

Spec = tuple[str, str, SoftArm, dict[str, Any]]
"""A run's scenario, controller, arm and the other keywords of ``run_scenario``."""


def _attempts(
    runs: ScenarioRuns,
    cells: Iterable[tuple[Any, ...]],
    spec: Callable[..., Spec],
    *,
    label: Callable[..., str],
    progress: Progress | None,
    dicts: int,
) -> Any:
    """Every cell's run (``spec(*cell)``) as an :class:`ActuatedRun`, nested by cell; a run
    that diverges or whose solver fails is recorded with its message (an unstable run is a
    result), one the reproduction made earlier is taken (its wall time None)."""

    def attempt(*cell: Any) -> Attempt:
        scenario, controller, arm, settings = spec(*cell)
        try:
            return runs.run(scenario, controller, arm=arm, **settings), None
        except (SimulationDiverged, SolverError) as exc:
            return None, f"{type(exc).__name__}: {' '.join(str(exc).split())}"

    def known(*cell: Any) -> Attempt | None:
        scenario, controller, arm, settings = spec(*cell)
        result = runs.known(scenario, controller, arm=arm, **settings)
        return None if result is None else (result, None)

    grid = run_grid(cells, attempt, label=label, progress=progress, known=known)
    return nested(
        {
            cell: ActuatedRun(_actuator(spec(*cell)[2]), *timed.value, timed.wall_time)
            for cell, timed in grid.items()
        },
        dicts,
    )


# ---- the studies ----------------------------------------------------------------------------


@dataclass
class LagRuns:
    """The runs through lagging chambers.

    Attributes:
        lags: the time constants T [s].
        scenarios: the scenarios.
        controllers: the controllers.
        chambers: the chambers (before retiming by :func:`finger_chambers`).
        settings: t_final [s], control_dt [s], integrator, physics_dt [s].
        runs: scenario -> controller -> one run per lag.
    """

    lags: tuple[float, ...]
    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    chambers: PressureLag
    settings: dict[str, Any]
    runs: dict[str, dict[str, list[ActuatedRun]]] = field(default_factory=dict)

    def summaries(self) -> dict[str, dict[str, list[dict[str, Any]]]]:
        """scenario -> controller -> :func:`run_summary` per lag."""
        _, _, p_min, p_max = self.chambers.static_map_parameters()
        bounds = (float(np.min(p_min)), float(np.max(p_max)))
        return {
            scenario: {
                ctrl: [run_summary(run, pressure_range=bounds) for run in runs]
                for ctrl, runs in by_controller.items()
            }
            for scenario, by_controller in self.runs.items()
        }


@dataclass
class ValveRuns:
    """The runs through valves with a pressure loop.

    Attributes:
        scenario: the scenario.
        supplies: the supply pressures [Pa] (gauge).
        conductances: the valve conductances [m³/(s·Pa)].
        controllers: the controllers (inside the pressure loop).
        loop_gain: the pressure loop's gain k.
        p_max: the highest pressure the loop asks for [Pa].
        settings: t_final [s], control_dt [s], integrator, physics_dt [s].
        runs: controller -> supply index -> conductance index -> run.
    """

    scenario: str
    supplies: tuple[float, ...]
    conductances: tuple[float, ...]
    controllers: tuple[str, ...]
    loop_gain: float
    p_max: float
    settings: dict[str, Any]
    runs: dict[str, list[list[ActuatedRun]]] = field(default_factory=dict)

    def equivalent_lags(self) -> list[list[PressureLag]]:
        """The equivalent lag of each (supply, conductance), supply-major."""
        return [
            [
                equivalent_lag(finger_valves(s, c), gain=self.loop_gain, p_max=self.p_max)
                for c in self.conductances
            ]
            for s in self.supplies
        ]

    def summaries(self) -> dict[str, list[list[dict[str, Any]]]]:
        """controller -> supply index -> conductance index -> :func:`run_summary`."""
        return {
            ctrl: [
                [run_summary(run, pressure_range=(0.0, self.p_max)) for run in row] for row in rows
            ]
            for ctrl, rows in self.runs.items()
        }


def _settings(
    t_final: float, control_dt: float, integrator: str, physics_dt: float | None
) -> dict[str, Any]:
    return {
        "t_final": t_final,
        "control_dt": control_dt,
        "integrator": integrator,
        "physics_dt": physics_dt,
    }


def run_lag_study(
    lags: Sequence[float] = LAGS,
    scenarios: Sequence[str] = LAG_SCENARIOS,
    controllers: Sequence[str] | None = None,
    *,
    arm: SoftArm = PAPER_ARM,
    chambers: PressureLag | None = None,
    t_final: float = 3.0,
    control_dt: float = 1e-3,
    integrator: str = STUDY_INTEGRATOR,
    physics_dt: float | None = None,
    runs: ScenarioRuns | None = None,
    progress: Progress | None = None,
) -> LagRuns:
    """Every scenario with every controller through chambers of every lag.

    Args:
        lags: the time constants T = T_up = T_down [s], each >= 0.
        scenarios: keys of :data:`softmpc.references.SCENARIOS`.
        controllers: registered names (None: every registered controller).
        arm: the arm (its own actuator is replaced by the chambers).
        chambers: the chambers (None: the finger's, :func:`finger_chambers`).
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        integrator: the plant integrator.
        physics_dt: plant step [s] (None: the integrator's default).
        runs: the reproduction's shared runs (None: a fresh record).
        progress: called with ``"scenario/controller/T"`` after each run.

    Returns:
        The runs (failed runs recorded, not raised).

    Raises:
        InvalidParameterError: no lags or scenarios, an unknown scenario or controller, a
            negative lag, an arm the scenarios do not fit.
    """
    names = study_controllers(controllers)
    times = tuple(float(t) for t in lags)
    if not times or not scenarios:
        raise InvalidParameterError(
            f"the lag study needs lags and scenarios, got {len(times)} lags and "
            f"{len(scenarios)} scenarios"
        )
    unknown = [s for s in scenarios if s not in FREE_SPACE_SCENARIOS]
    if unknown:
        raise InvalidParameterError(
            f"scenarios must be of {list(FREE_SPACE_SCENARIOS)} (the lag study runs in free "
            f"space), got {unknown}"
        )
    base = finger_chambers(0.0, chambers)
    arms = [_with_actuator(arm, finger_chambers(t, base)) for t in times]  # checks each T
    settings = _settings(t_final, control_dt, integrator, physics_dt)
    done = _attempts(
        ScenarioRuns() if runs is None else runs,
        product(scenarios, names, range(len(times))),
        lambda scenario, name, i: (scenario, name, arms[i], settings),
        label=lambda scenario, name, i: f"{scenario}/{name}/T={times[i] * 1e3:g} ms",
        progress=progress,
        dicts=2,
    )
    return LagRuns(times, tuple(scenarios), names, base, settings, done)


def run_valve_study(
    supplies: Sequence[float] = SUPPLIES,
    conductances: Sequence[float] = CONDUCTANCES,
    controllers: Sequence[str] | None = None,
    *,
    scenario: str = "ramp",
    arm: SoftArm = PAPER_ARM,
    loop_gain: float = LOOP_GAIN,
    p_max: float = FINGER_P_MAX,
    t_final: float = 3.0,
    control_dt: float = 1e-3,
    integrator: str = STUDY_INTEGRATOR,
    physics_dt: float | None = None,
    runs: ScenarioRuns | None = None,
    progress: Progress | None = None,
) -> ValveRuns:
    """A scenario through valves with a pressure loop, for every supply and conductance.

    Args:
        supplies: supply pressures [Pa] (gauge), each > 0.
        conductances: valve conductances [m³/(s·Pa)], each > 0.
        controllers: registered names (None: those of :data:`VALVE_CONTROLLERS` that are
            registered).
        scenario: a key of :data:`softmpc.references.SCENARIOS`.
        arm: the arm (its own actuator is replaced by the valves).
        loop_gain: the pressure loop's gain k.
        p_max: the highest pressure the loop asks for [Pa] (at most the supply's).
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        integrator: the plant integrator.
        physics_dt: plant step [s] (None: the integrator's default).
        runs: the reproduction's shared runs (None: a fresh record).
        progress: called with ``"valve/controller/supply/C"`` after each run.

    Returns:
        The runs (failed runs recorded, not raised).

    Raises:
        InvalidParameterError: no supplies or conductances, a bad value, an unknown
            scenario or controller.
    """
    if controllers is None:
        controllers = [name for name in VALVE_CONTROLLERS if name in CONTROLLERS]
    names = study_controllers(controllers)
    if not supplies or not conductances:
        raise InvalidParameterError(
            f"the valve study needs supplies and conductances, got {len(supplies)} and "
            f"{len(conductances)}"
        )
    free_space_scenario(scenario, "the valve study")
    arms = [[_with_actuator(arm, finger_valves(s, c)) for c in conductances] for s in supplies]
    settings = _settings(t_final, control_dt, integrator, physics_dt)
    loop = settings | {"loop_gain": loop_gain, "pressure_limit": p_max}
    done = _attempts(
        ScenarioRuns() if runs is None else runs,
        product(names, range(len(supplies)), range(len(conductances))),
        lambda name, i, j: (scenario, name, arms[i][j], loop),
        label=lambda name, i, j: f"valve/{name}/{supplies[i] / 1e3:g} kPa/C={conductances[j]:g}",
        progress=progress,
        dicts=1,
    )
    return ValveRuns(
        scenario,
        tuple(float(s) for s in supplies),
        tuple(float(c) for c in conductances),
        names,
        float(loop_gain),
        float(p_max),
        settings,
        done,
    )


# ---- both -----------------------------------------------------------------------------------


@dataclass
class ActuationRuns:
    """The lag study and, optionally, the valve study.

    Attributes:
        lag: the runs through lagging chambers.
        valve: the runs through valves (None: not run).
        preset: which configuration ran (``"full"``, ``"quick"`` or ``"custom"``).
    """

    lag: LagRuns
    valve: ValveRuns | None
    preset: str = "custom"


PRESETS: dict[str, dict[str, Any]] = {
    "full": {
        "lags": LAGS,
        "scenarios": LAG_SCENARIOS,
        "supplies": SUPPLIES,
        "conductances": CONDUCTANCES,
    },
    "quick": {
        "lags": (0.0, 0.02, 0.05),
        "scenarios": ("ramp",),
        "supplies": (250e3,),
        "conductances": (1e-9,),
    },
}
"""The study's configurations: ``full`` (docs/actuation.md) and ``quick`` (``softmpc
reproduce``: the ramp at T = 0, 20 and 50 ms, and the default valve)."""


def preset_runs(preset: str, controllers: Sequence[str] | None = None) -> int:
    """The number of runs of a preset (for progress bars)."""
    config = PRESETS[preset]
    lag = len(config["lags"]) * len(config["scenarios"]) * len(study_controllers(controllers))
    valves = [name for name in VALVE_CONTROLLERS if name in CONTROLLERS]
    return lag + len(config["supplies"]) * len(config["conductances"]) * len(valves)


def run_actuation_study(
    preset: str = "full",
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = 3.0,
    control_dt: float = 1e-3,
    integrator: str = STUDY_INTEGRATOR,
    physics_dt: float | None = None,
    controllers: Sequence[str] | None = None,
    valves: bool = True,
    runs: ScenarioRuns | None = None,
    progress: Progress | None = None,
) -> ActuationRuns:
    """The lag study and the valve study of a preset of :data:`PRESETS`.

    Raises:
        InvalidParameterError: an unknown preset, or as :func:`run_lag_study`.
    """
    if preset not in PRESETS:
        raise InvalidParameterError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    config = PRESETS[preset]
    common: dict[str, Any] = {
        "arm": arm,
        "t_final": t_final,
        "control_dt": control_dt,
        "integrator": integrator,
        "physics_dt": physics_dt,
        "runs": ScenarioRuns() if runs is None else runs,
        "progress": progress,
    }
    lag = run_lag_study(config["lags"], config["scenarios"], controllers, **common)
    valve = (
        run_valve_study(config["supplies"], config["conductances"], **common) if valves else None
    )
    return ActuationRuns(lag, valve, preset)
