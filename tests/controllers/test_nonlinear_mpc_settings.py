"""NonlinearMPC's settings groups (softmpc.controllers.nonlinear_mpc.settings): the
defaults written once, the keywords and a settings object building the same controller,
each group's checks."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from softmpc import PAPER_ARM, CurvatureDynamics, NonlinearMPC, Plant, PressureLag
from softmpc.controllers import CONTROLLERS
from softmpc.controllers.nonlinear_mpc import (
    Circle,
    ConstraintSettings,
    CostSettings,
    NonlinearMPCSettings,
    ShootingSettings,
    SolverSettings,
)
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError

DT = 1e-3


@pytest.fixture(scope="module")
def dyn() -> CurvatureDynamics:
    return CurvatureDynamics(PAPER_ARM)


def test_the_constructor_s_defaults_are_the_groups_defaults() -> None:
    """The keyword defaults the registry records (metrics.json) are the groups' fields, in
    the constructor's order: shooting, cost, constraints, solver."""
    signature = inspect.signature(NonlinearMPC).parameters
    constructor = {
        name: p.default for name, p in signature.items() if name not in ("dyn_or_plant", "dt")
    }
    assert constructor == NonlinearMPCSettings().keywords()
    assert list(constructor) == list(NonlinearMPCSettings().keywords())
    assert dict(CONTROLLERS["nonlinear-mpc"].defaults) == constructor
    assert constructor["horizon"] == 20
    assert constructor["interval"] == 5e-3
    assert constructor["obstacles"] == ()
    assert constructor["point_fractions"] == (1.0,)


def test_a_settings_object_builds_the_controller_the_keywords_build(dyn) -> None:
    settings = NonlinearMPCSettings(
        shooting=ShootingSettings(horizon=8, interval=4e-3),
        cost=CostSettings(tip_target=(0.05, 0.1), rate_weight=1e-3),
        constraints=ConstraintSettings(
            u_min=-0.3, u_max=0.3, obstacles=[("circle", (0.06, 0.08), 0.01)]
        ),
        solver=SolverSettings(initial_iterations=4),
    )
    grouped = NonlinearMPC.from_settings(dyn, settings, dt=DT)
    flat = NonlinearMPC(
        dyn,
        dt=DT,
        horizon=8,
        interval=4e-3,
        tip_target=(0.05, 0.1),
        rate_weight=1e-3,
        u_min=-0.3,
        u_max=0.3,
        obstacles=[("circle", (0.06, 0.08), 0.01)],
        initial_iterations=4,
    )
    assert (grouped.N, grouped.h, grouped.initial_iterations) == (8, 4e-3, 4)
    assert grouped.weights == flat.weights
    assert grouped.settings.shooting == flat.settings.shooting
    assert grouped.settings.solver == flat.settings.solver
    assert isinstance(grouped.settings.constraints.obstacles[0], Circle)
    q, dq = np.array([0.1, -0.05]), np.zeros(2)
    np.testing.assert_allclose(
        grouped(0.0, q, dq, None), flat(0.0, q, dq, None), rtol=1e-9, atol=1e-12
    )


def test_the_cost_fills_its_defaults_from_the_plant(dyn) -> None:
    torque = CostSettings().weights(Plant(dyn))
    assert (torque.tracking, torque.effort, torque.rate, torque.terminal) == (
        1.0,
        1e-4,
        1e-2,
        10.0,
    )
    tip = CostSettings(tip_target=(0.05, 0.1)).weights(Plant(dyn))
    np.testing.assert_allclose(tip.tracking, 1.0 / np.sum(PAPER_ARM.lengths) ** 2, rtol=1e-15)
    chambers = Plant(dyn, PressureLag(gain=2e-6, tau_up=0.01, tau_down=0.01))
    np.testing.assert_allclose(CostSettings().weights(chambers).effort, 1e-4 * 4e-12, rtol=1e-15)


def test_each_group_checks_its_values() -> None:
    with pytest.raises(InvalidParameterError, match=r"horizon must be an integer in \[1, 1000\]"):
        ShootingSettings(horizon=1001)
    with pytest.raises(SoftMPCTypeError, match=r"horizon must be an integer >= 1, got 2.5"):
        ShootingSettings(horizon=2.5)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match=r"tracking_weight must be > 0 \[1/m²\]"):
        CostSettings(tip_target=(0.05, 0.1), tracking_weight=0.0)
    with pytest.raises(InvalidParameterError, match=r"tracking_weight must be > 0 \[1/rad²\]"):
        CostSettings(tracking_weight=0.0)
    with pytest.raises(ShapeError, match=r"tip_target must have shape \(2,\) or \(3,\)"):
        CostSettings(tip_target=(0.1, 0.1, 0.0, 0.0))
    assert CostSettings(tip_target=(0.1, 0.1, 0.0)).tip_target == (0.1, 0.1, 0.0)
    with pytest.raises(InvalidParameterError, match=r"slack_quadratic must be > 0 \[cost/m²\]"):
        ConstraintSettings(slack_quadratic=0.0)
    with pytest.raises(InvalidParameterError, match=r"qp_max_iter must be an integer >= 1"):
        SolverSettings(qp_max_iter=0)
    assert ConstraintSettings(point_fractions=(1.0, 0.5, 0.5)).point_fractions == (0.5, 1.0)
    assert CostSettings(tip_target=np.array([0.05, 0.1])).tip_target == (0.05, 0.1)
