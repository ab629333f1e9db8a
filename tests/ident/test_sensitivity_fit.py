"""The fit's sensitivity Jacobian: against central differences of the same rollout, and the
fit with it against the fit with finite differences."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from softmpc.errors import InvalidParameterError
from softmpc.ident.data import as_records
from softmpc.ident.excite import excite
from softmpc.ident.fit import fit
from softmpc.ident.parameters import parametrise
from softmpc.ident.problem import Problem
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import PAPER_ARM

pytest.importorskip("softmpc.model._dynamics_core")

LAG = PressureLag(gain=1e-6, p_min=0.0, p_max=150e3, tau_up=0.03, tau_down=0.05, delay=0.0123)


def _central_jacobian(problem: Problem, x: np.ndarray) -> np.ndarray:
    columns = []
    for j in range(x.shape[0]):
        step = 1e-5 * max(1.0, abs(x[j]))  # an offset [Pa] by 1e-5 of its value
        up, down = x.copy(), x.copy()
        up[j] += step
        down[j] -= step
        columns.append((problem.residuals(up) - problem.residuals(down)) / (2.0 * step))
    return np.column_stack(columns)


def _check(problem: Problem, x: np.ndarray) -> None:
    assert problem.sensitive
    J = problem.jacobian(x, problem.residuals(x), problem.bounds()[1])
    reference = _central_jacobian(problem, x)
    for j in range(x.shape[0]):
        peak = np.max(np.abs(reference[:, j]))
        assert peak > 0.0, problem.parametrisation.labels + ["ξ"] * problem.states.size
        np.testing.assert_allclose(J[:, j], reference[:, j], rtol=0.0, atol=1e-6 * peak)


def test_ideal_torque_columns_match_central_differences_of_the_rollout():
    arm = dataclasses.replace(
        PAPER_ARM,
        segments=tuple(dataclasses.replace(s, inertia=2e-6) for s in PAPER_ARM.segments),
    )
    true = arm.scaled(stiffness=1.2, damping=0.8, mass=1.1)
    data = excite(true, "steps", 0.6, noise=0.0, seed=3)
    par = parametrise(arm, ("stiffness", "damping", "mass", "inertia:shared"))
    problem = Problem(par, as_records(data, arm), initial_state="estimate")
    _check(problem, problem.start(par.theta0()))


def test_pressure_lag_columns_match_central_differences_of_the_rollout():
    arm = dataclasses.replace(PAPER_ARM, actuator=LAG)  # a delay between two periods
    true = dataclasses.replace(PAPER_ARM, actuator=dataclasses.replace(LAG, delay=0.012))
    data = excite(true, "steps", 0.6, noise=0.0, seed=4)
    names = ("gain:shared", "tau_up:shared", "tau_down", "delay", "offset", "stiffness:shared")
    par = parametrise(arm, names)
    problem = Problem(par, as_records(data, arm), initial_state="estimate")
    x = problem.start(par.theta0())
    # Away from the lag's kinks: every command above p_min (offsets [Pa]) and the initial
    # pressures off the command (ξ's z0 / 1e5 Pa).
    x[par.labels.index("offset1")] = 2e3
    x[par.labels.index("offset2")] = 1.5e3
    x[-2:] = (0.2, 0.3)
    _check(problem, x)


def test_an_unknown_jacobian_is_refused():
    par = parametrise(PAPER_ARM, ("stiffness",))
    data = excite(PAPER_ARM, "steps", 0.2, noise=0.0, seed=1)
    with pytest.raises(
        InvalidParameterError, match="jacobian must be one of sensitivity, fd, got 'exact'"
    ):
        Problem(par, as_records(data, PAPER_ARM), jacobian="exact")


def test_models_the_rollout_does_not_cover_fall_back_to_finite_differences():
    data = as_records(excite(PAPER_ARM, "steps", 0.2, noise=0.0, seed=1), PAPER_ARM)
    assert Problem(parametrise(PAPER_ARM, ("stiffness",)), data).sensitive
    assert not Problem(parametrise(PAPER_ARM, ("stiffness",)), data, backend="numpy").sensitive
    # relaxation gives the elastic arm viscoelastic branches, which the rollout lacks
    assert not Problem(parametrise(PAPER_ARM, ("stiffness", "relaxation")), data).sensitive


@pytest.mark.timeout(300)
def test_the_fit_with_sensitivities_agrees_with_the_fit_by_finite_differences():
    """The same estimates within 0.1 standard errors, on a short record."""
    true = PAPER_ARM.scaled(stiffness=1.3, damping=0.75, mass=1.2)
    data = excite(true, "steps", 2.0, noise=1e-3, seed=1)
    names = ("stiffness", "damping", "mass")
    ours = fit(data, PAPER_ARM, names, jacobian="sensitivity")
    theirs = fit(data, PAPER_ARM, names, jacobian="fd")
    for label, value in theirs.values.items():
        assert abs(ours.values[label] - value) <= 0.1 * theirs.stderr[label], label
        np.testing.assert_allclose(ours.stderr[label], theirs.stderr[label], rtol=0.05)
