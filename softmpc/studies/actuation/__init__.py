"""Pressure actuation: the paper's scenarios through lagging chambers and through valves.

``runs`` holds the finger's actuators, the lag and valve studies and their presets;
``metrics`` the summary of one run (stability, pressures, limits); ``report`` the study's
``actuation`` key of ``metrics.json``, its Markdown and its figures; ``study`` registers it
in :data:`softmpc.studies.STUDIES` as ``actuation`` (docs/actuation.md).
"""

from softmpc.studies.actuation.metrics import (
    FINAL_WINDOW,
    STABLE_RMS,
    ActuatedRun,
    chamber_pressures,
    command_limits,
    is_stable,
    limit_switches,
    run_summary,
)
from softmpc.studies.actuation.report import (
    LAG_FIGURE,
    PRESSURE_FIGURE,
    TRACE_LAG,
    VALVE_FIGURE,
    actuation_document,
    actuation_figures,
    actuation_markdown,
)
from softmpc.studies.actuation.runs import (
    CONDUCTANCES,
    FINGER_GAIN,
    FINGER_P_MAX,
    LAG_SCENARIOS,
    LAGS,
    PRESETS,
    STUDY_INTEGRATOR,
    SUPPLIES,
    VALVE_CONTROLLERS,
    ActuationRuns,
    LagRuns,
    ValveRuns,
    finger_chambers,
    finger_valves,
    preset_runs,
    run_actuation_study,
    run_lag_study,
    run_valve_study,
    study_controllers,
)
from softmpc.studies.actuation.study import ActuationStudy

__all__ = [
    "CONDUCTANCES",
    "FINAL_WINDOW",
    "FINGER_GAIN",
    "FINGER_P_MAX",
    "LAGS",
    "LAG_FIGURE",
    "LAG_SCENARIOS",
    "PRESETS",
    "PRESSURE_FIGURE",
    "STABLE_RMS",
    "STUDY_INTEGRATOR",
    "SUPPLIES",
    "TRACE_LAG",
    "VALVE_CONTROLLERS",
    "VALVE_FIGURE",
    "ActuatedRun",
    "ActuationRuns",
    "ActuationStudy",
    "LagRuns",
    "ValveRuns",
    "actuation_document",
    "actuation_figures",
    "actuation_markdown",
    "chamber_pressures",
    "command_limits",
    "finger_chambers",
    "finger_valves",
    "is_stable",
    "limit_switches",
    "preset_runs",
    "run_actuation_study",
    "run_lag_study",
    "run_summary",
    "run_valve_study",
    "study_controllers",
]
