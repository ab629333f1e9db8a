"""FixedStep: the plant over a device period in a bounded time, chosen and checked at start-up."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc.errors import InvalidParameterError, SimulationDiverged
from softmpc.io.arm_file import load_arm
from softmpc.model.plant import Plant
from softmpc.realtime.fixed_step import ACCURACY, FixedStep
from softmpc.sim.integrators import integrator_class

MODELS = Path(__file__).resolve().parents[2] / "models"


def _plant(arm: softmpc.SoftArm, backend: str = "auto") -> Plant:
    return Plant(softmpc.CurvatureDynamics(arm, backend=backend))


@pytest.mark.parametrize(
    ("name", "rate", "substeps"),
    [("paper", 1000.0, 1), ("paper", 500.0, 2), ("three_segment_arm.toml", 1000.0, 4)],
)
def test_choose_takes_the_fewest_accurate_substeps_and_checks_them(
    name: str, rate: float, substeps: int
) -> None:
    """Measured: the paper's arm at 1 kHz 4.9e-5 rad off with one substep; at 500 Hz 1.1e-4
    with one, 4.9e-5 with two; the three-segment arm at 1 kHz 1.5e-4 with two, 2.3e-5 with four."""
    arm = softmpc.PAPER_ARM if name == "paper" else load_arm(MODELS / name)
    plant = _plant(arm)
    step = FixedStep.choose(plant, 1 / rate, np.zeros(plant.n), np.zeros(plant.n_u))
    assert step.substeps == substeps
    assert step.error is not None
    assert step.error <= ACCURACY
    assert step.spectral_radius is not None
    assert 0.9 < step.spectral_radius < 1.0  # stable, and the slow modes barely decay in 1 ms
    assert step.cost is not None
    assert step.cost > 0.0
    assert f"{substeps} exprb43 substeps a period of {1e3 / rate:g} ms" in step.describe()


def test_the_error_controlled_integration_refines_where_the_fixed_step_does_not() -> None:
    """What the device cannot afford: in a violent transient (8 N·m from 50 rad/s) the
    simulation's exprb43 needs many substeps for its 1e-8 rad; the device's step keeps its
    count (its accuracy is checked on the test motion instead)."""
    plant = _plant(softmpc.PAPER_ARM)
    x_fast = plant.initial_state(np.array([0.5, -0.5]), np.array([50.0, -50.0]))
    controlled = integrator_class("exprb43")(plant, 1e-3, None, x_fast)
    controlled.advance(x_fast, np.array([8.0, -8.0]), 0.0, None)
    assert controlled.substeps >= 8
    step = FixedStep(plant, 1e-3, 1)
    assert np.isfinite(step.advance(x_fast, np.array([8.0, -8.0]))).all()
    assert step.substeps == 1


def test_the_numpy_path_is_the_compiled_one() -> None:
    """Exprb43.advance_fixed through the compiled core and through NumPy: the same step."""
    x = np.array([0.2, -0.1, 3.0, -2.0])
    u = np.array([0.05, -0.02])
    compiled = FixedStep(_plant(softmpc.PAPER_ARM, "compiled"), 1e-3, 2).advance(x, u)
    reference = FixedStep(_plant(softmpc.PAPER_ARM, "numpy"), 1e-3, 2).advance(x, u)
    np.testing.assert_allclose(compiled, reference, rtol=1e-6, atol=1e-9)


def test_a_divergence_is_reported_not_returned() -> None:
    step = FixedStep(_plant(softmpc.PAPER_ARM), 1e-3, 1)
    with pytest.raises(SimulationDiverged, match=r"simulation diverged at t = 0\.001 s"):
        step.advance(np.zeros(4), np.array([1e4, -1e4]))


def test_a_rate_too_low_for_any_fixed_step_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    plant = _plant(softmpc.PAPER_ARM)
    with pytest.raises(InvalidParameterError, match=r"the device's period of 2000 ms must be "
                       r"short enough to integrate the arm's test motion"):  # fmt: skip
        FixedStep.choose(plant, 2.0, np.zeros(2), np.zeros(2))
    monkeypatch.setattr("softmpc.realtime.fixed_step.MAX_SUBSTEPS", 1)  # 500 Hz needs 2
    with pytest.raises(InvalidParameterError, match=r"integrable in at most 1 fixed substeps a "
                       r"period of 2 ms: with 1 the test motion is 0.00011 rad off"):  # fmt: skip
        FixedStep.choose(plant, 2e-3, np.zeros(2), np.zeros(2))
    with pytest.raises(InvalidParameterError, match="substeps must be an integer >= 1, got 0"):
        FixedStep(plant, 1e-3, 0)


def _period_cpu(advance, plant: Plant, periods: int = 300) -> np.ndarray:
    """CPU time of each period's integration [s] on the paper's MPC ramp from straight
    (the loop without delay at 1 kHz), the command from the integrated state."""
    import time

    from softmpc.controllers import plant_controller

    controller = plant_controller("mpc", plant, dt=1e-3)
    x = plant.initial_state(np.zeros(2), np.zeros(2))
    times = np.empty(periods)
    for k in range(periods):
        u = controller(k * 1e-3, x[:2], x[2:], softmpc.paper_ramp)
        started = time.thread_time()
        x = advance(x, u, k * 1e-3)
        times[k] = time.thread_time() - started
    return times


def test_the_first_periods_cost_what_the_steady_state_does() -> None:
    """Issue 23's root cause, without a link: over the ramp's first transient the
    simulation's error-controlled exprb43 (what the device integrated with) refines its
    substeps and its first 16 periods cost several times its steady state (measured: 8x);
    the device's fixed step costs the same from the first period (measured: 1.0x)."""
    plant = _plant(softmpc.PAPER_ARM)
    fixed = FixedStep.choose(plant, 1e-3, np.zeros(2), np.zeros(2))
    controlled = integrator_class("exprb43")(plant, 1e-3, None, np.zeros(4))

    def factor(times: np.ndarray) -> float:
        return float(np.median(times[:16]) / np.median(times[16:]))

    assert factor(_period_cpu(fixed.advance, plant)) <= 2.0
    before = _period_cpu(lambda x, u, t: controlled.advance(x, u, t, None), plant)
    assert factor(before) > 3.0
