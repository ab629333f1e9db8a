"""The actuation study: the scenarios through lagging chambers and through valves."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex

import softmpc.controllers.for_plant
from softmpc import PAPER_ARM, PID, CurvatureDynamics, Plant, PressureLag, simulate
from softmpc.analysis.plots import save_figure
from softmpc.controllers import CONTROLLERS, ConstrainedMPC, InverseActuator, plant_controller
from softmpc.controllers.pressure_loop import PressureLoop
from softmpc.controllers.registry import ControllerRegistry
from softmpc.errors import InvalidParameterError
from softmpc.io.arm_file import load_arm
from softmpc.references import paper_ramp
from softmpc.studies.actuation import (
    FINGER_GAIN,
    FINGER_P_MAX,
    LAG_FIGURE,
    PRESSURE_FIGURE,
    VALVE_FIGURE,
    ActuationRuns,
    actuation_document,
    actuation_figures,
    actuation_markdown,
    chamber_pressures,
    finger_valves,
    run_lag_study,
    run_valve_study,
)

PNG = b"\x89PNG\r\n\x1a\n"
T_FINAL = 0.2
LAGS = (0.0, 0.02)
NAMES = ("pid", "constrained-mpc")


@pytest.fixture(scope="module")
def study() -> ActuationRuns:
    lag = run_lag_study(LAGS, ("ramp",), NAMES, t_final=T_FINAL)
    valve = run_valve_study((250e3,), (1e-9,), ("pid",), t_final=T_FINAL)
    return ActuationRuns(lag, valve)


def test_the_chambers_are_the_finger_files() -> None:
    finger = Path(__file__).resolve().parents[2] / "models" / "pneumatic_finger.toml"
    chambers = load_arm(finger).actuator
    assert isinstance(chambers, PressureLag)
    gain, _, p_min, p_max = chambers.static_map_parameters()
    np.testing.assert_array_equal(gain, FINGER_GAIN)
    np.testing.assert_array_equal(p_min, 0.0)
    np.testing.assert_array_equal(p_max, FINGER_P_MAX)


def test_the_document(study: ActuationRuns) -> None:
    doc = actuation_document(study)
    assert json.loads(json.dumps(doc)) == doc  # JSON-ready
    lag = doc["lag"]
    assert lag["settings"]["lags_s"] == list(LAGS)
    assert lag["settings"]["t_final"] == T_FINAL
    assert list(lag["scenarios"]) == ["ramp"]
    assert list(lag["scenarios"]["ramp"]) == list(NAMES)
    for summaries in lag["scenarios"]["ramp"].values():
        assert len(summaries) == len(LAGS)
        for s in summaries:
            assert s["status"] == "ok"
            assert len(s["tip_error_final_mm"]) == 2
            assert len(s["pressure_max_Pa"]) == 2
            assert 0.0 <= s["at_limit_fraction"] <= 1.0
            assert s["curvature_error_rms_rad"] > 0.0
            assert s["wall_time_s"] > 0.0
    valve = doc["valve"]
    assert valve["settings"]["supplies_Pa"] == [250e3]
    assert len(valve["equivalent_lags"]) == 1
    assert valve["equivalent_lags"][0][0]["tau_up_s"] > 0.0
    assert valve["controllers"]["pid"][0][0]["status"] == "ok"
    markdown = actuation_markdown(doc)
    assert "| ConstrainedMPC | 20 |" in markdown
    assert "| T = 0 ms | T = 20 ms |" in markdown


def test_the_figures(study: ActuationRuns, tmp_path: Path) -> None:
    figures = actuation_figures(study)
    assert set(figures) == {LAG_FIGURE, PRESSURE_FIGURE, VALVE_FIGURE}
    for name, fig in figures.items():
        save_figure(fig, tmp_path / name)
        assert (tmp_path / name).read_bytes()[:8] == PNG
    # Each controller in its registry colour (matplotlib reports it as RGBA).
    (lag_axes,) = figures[LAG_FIGURE].axes
    colours = {line.get_label(): line.get_color() for line in lag_axes.get_lines()}
    for name in NAMES:
        assert to_hex(colours[CONTROLLERS[name].label]) == to_hex(CONTROLLERS[name].color)


def test_pressures_stay_within_the_chambers_limits(study: ActuationRuns) -> None:
    for runs in study.lag.runs["ramp"].values():
        for run in runs:
            p = chamber_pressures(run)
            assert p.min() >= 0.0
            assert p.max() <= FINGER_P_MAX
            assert p.max() > 1e3  # the chambers did fill
    for by_controller in study.lag.summaries()["ramp"].values():
        assert all(s["pressures_within_limits"] for s in by_controller)
    valve_run = study.valve.runs["pid"][0][0] if study.valve else None
    assert valve_run is not None
    assert valve_run.result is not None
    assert valve_run.result.u is not None
    assert np.all(np.abs(valve_run.result.u) <= 1.0)
    assert chamber_pressures(valve_run).min() >= -1e-6  # never below the atmosphere


def test_an_ideal_pressure_source_is_the_ideal_torque() -> None:
    """T = 0 with room to spare (±1 MPa): PID through the inverse map is the torque run; a
    lag moves it away, less as the lag shrinks."""
    wide = PressureLag(gain=1e-6, p_min=-1e6, p_max=1e6)
    lag = run_lag_study((0.0, 1e-4, 1e-3), ("ramp",), ("pid",), chambers=wide, t_final=0.3)
    ideal = simulate(CurvatureDynamics(PAPER_ARM), PID(), paper_ramp, 0.3, integrator="dp5")
    runs = lag.runs["ramp"]["pid"]
    assert runs[0].result is not None
    np.testing.assert_allclose(runs[0].result.q, ideal.q, atol=1e-9)
    apart = []
    for run in runs[1:]:
        assert run.result is not None
        apart.append(np.abs(run.result.q - ideal.q).max())
    assert 1e-6 < apart[0] < apart[1] / 3.0


def test_a_run_that_diverges_is_recorded_not_raised() -> None:
    """DP5 at 1 ms diverges on this arm: the run is unstable, with the error's message."""
    lag = run_lag_study((0.0,), ("ramp",), ("pid",), t_final=0.01, physics_dt=1e-3)
    (summary,) = lag.summaries()["ramp"]["pid"]
    assert summary["status"] == "SimulationDiverged"
    assert summary["stable"] is False
    assert "simulation diverged at t = " in summary["failure"]
    assert "curvature_error_rms_rad" not in summary
    assert "diverged (SimulationDiverged)" in actuation_markdown(
        actuation_document(ActuationRuns(lag, None))
    )


def test_constrained_mpc_plans_within_the_chambers_torque_box() -> None:
    plant = Plant(CurvatureDynamics(PAPER_ARM), PressureLag(gain=1e-6, p_max=150e3))
    ctrl = plant_controller("constrained-mpc", plant, dt=1e-3)
    assert isinstance(ctrl, InverseActuator)
    assert isinstance(ctrl.controller, ConstrainedMPC)
    np.testing.assert_allclose(ctrl.controller.tau_min, [0.0, 0.0], atol=0.0)
    np.testing.assert_allclose(ctrl.controller.tau_max, [0.15, 0.15], rtol=1e-12)


class FixedPressure:
    """An "actuator" controller: pressures [Pa] straight from a Plant model."""

    def __init__(self, model: Plant, dt: float) -> None:
        self.model, self.dt = model, dt

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.full(2, 40e3)


@pytest.fixture
def with_actuator_controller(monkeypatch: pytest.MonkeyPatch) -> ControllerRegistry:
    registry = ControllerRegistry()

    registry.add(
        "fixed-pressure",
        label="Fixed",
        controller=FixedPressure,
        limits="refuse",
        tags=("actuator",),
    )
    registry.add("pid", label="PID", limits="native", build=CONTROLLERS["pid"].build)
    monkeypatch.setattr(softmpc.controllers.for_plant, "CONTROLLERS", registry)
    return registry


@pytest.mark.usefixtures("with_actuator_controller")
def test_an_actuator_controller_is_built_on_the_plant() -> None:
    dyn = CurvatureDynamics(PAPER_ARM)
    plant = Plant(dyn, PressureLag(gain=1e-6, p_max=150e3))
    ctrl = plant_controller("fixed-pressure", plant, dt=1e-3)
    assert isinstance(ctrl, FixedPressure)
    assert ctrl.model is plant
    valves = Plant(dyn, finger_valves(250e3, 1e-9))
    loop = plant_controller("fixed-pressure", valves, dt=1e-3, pressure_limit=150e3)
    assert isinstance(loop, PressureLoop)
    assert isinstance(loop.controller, FixedPressure)
    model = loop.controller.model  # the loop's equivalent lag
    assert isinstance(model.actuator, PressureLag)
    np.testing.assert_array_equal(model.actuator.static_map_parameters()[3], 150e3)
    res = simulate(valves, loop, paper_ramp, 0.2, integrator="dp5")
    assert res.z is not None
    np.testing.assert_allclose(res.z[-1], 40e3, rtol=1e-3)  # held by the loop


def test_bad_studies_are_refused() -> None:
    with pytest.raises(InvalidParameterError, match="controller must be one of"):
        run_lag_study((0.0,), ("ramp",), ("no-such",))
    with pytest.raises(InvalidParameterError, match=r"scenarios must be of \['ramp', 'sine'\]"):
        run_lag_study((0.0,), ("walk",), ("pid",))
    with pytest.raises(InvalidParameterError, match="tau_up must be >= 0"):
        run_lag_study((-0.01,), ("ramp",), ("pid",))
    with pytest.raises(InvalidParameterError, match="supplies and conductances"):
        run_valve_study((), (1e-9,), ("pid",))
