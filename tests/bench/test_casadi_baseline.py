"""The CasADi + IPOPT baseline: its model against softmpc's, its optimum against NonlinearMPC's.

The baseline's dynamics come from an independent derivation (the Lagrangian of the arc
geometry in CasADi, no RPPR chain, no Pinocchio), so agreeing with
:meth:`CurvatureDynamics.forward` to round-off checks both. The optimal costs: IPOPT run
to its tolerance 1e-10 and NonlinearMPC's SQP iterated to convergence on the same frozen
problem must agree to 1e-4 relative (issue's limit), and IPOPT's optimum, evaluated by
softmpc's own :func:`ocp_cost`, must be IPOPT's objective (the same problem posed).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi", reason="the CasADi baseline needs casadi (the bench extra)")

from softmpc import PAPER_ARM, CurvatureDynamics, Segment, SoftArm
from softmpc.bench.casadi_baseline import CasadiArm, CasadiOcp
from softmpc.bench.scenarios import ramp_state
from softmpc.controllers.nonlinear_mpc import NonlinearMPC, ocp_constraints, ocp_cost
from softmpc.errors import InvalidParameterError
from softmpc.model.half_sinc import SERIES_THRESHOLD
from softmpc.model.kinematics import arc_points, tip_position
from softmpc.model.plant import Plant
from softmpc.references import paper_ramp
from softmpc.studies.actuation import finger_chambers


def _arm(n: int) -> SoftArm:
    """n segments of different lengths, masses and inertias (inertia is not 0 here)."""
    return SoftArm(
        segments=tuple(
            Segment(
                length=0.05 + 0.01 * i,
                mass=0.02 + 0.003 * i,
                stiffness=0.07,
                damping=0.003,
                inertia=1e-6 * (i + 1),
            )
            for i in range(n)
        )
    )


def _configurations(n: int, rng: np.random.Generator) -> list[np.ndarray]:
    edge = SERIES_THRESHOLD
    fixed = [np.zeros(n), np.full(n, edge * (1 - 1e-9)), np.full(n, edge * (1 + 1e-9))]
    return fixed + [rng.uniform(-1.5, 1.5, n) for _ in range(6)]


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_casadi_dynamics_are_softmpcs(n: int, rng: np.random.Generator) -> None:
    arm = PAPER_ARM if n == 2 else _arm(n)
    dyn, model = CurvatureDynamics(arm), CasadiArm(arm)
    for q in _configurations(n, rng):
        dq, tau = rng.uniform(-2.0, 2.0, n), rng.uniform(-0.1, 0.1, n)
        ddq = dyn.forward(q, dq, tau)
        scale = max(1.0, float(np.max(np.abs(ddq))))
        np.testing.assert_allclose(
            np.asarray(model.forward(q, dq, tau)).ravel(), ddq, rtol=0, atol=1e-10 * scale
        )
        M = dyn.mass_matrix(q)
        np.testing.assert_allclose(
            np.asarray(model.mass_matrix(q)), M, rtol=0, atol=1e-12 * np.max(np.abs(M))
        )


def test_casadi_points_are_the_arcs(rng: np.random.Generator) -> None:
    arm = _arm(3)
    fractions = (0.25, 0.5, 1.0)
    model = CasadiArm(arm, fractions)
    for q in _configurations(3, rng):
        along = arc_points(q, arm, samples_per_segment=4)[1:]  # quarter points of each arc
        picked = np.delete(along, [2 + 4 * i for i in range(3)], axis=0)  # drop the 3/4s
        np.testing.assert_allclose(np.asarray(model.points(q)).T, picked, rtol=0, atol=1e-14)
        np.testing.assert_allclose(
            np.asarray(model.tip(q)).ravel(), tip_position(q, arm), rtol=0, atol=1e-14
        )


def _frozen_problem(**settings: object) -> tuple[NonlinearMPC, object]:
    """NonlinearMPC's problem on the paper's ramp at t = 0.5 s (the default run's state)."""
    dyn = CurvatureDynamics(PAPER_ARM)
    q, dq, _ = ramp_state(dyn, 0.5)
    controller = NonlinearMPC(dyn, dt=1e-3, **settings)  # type: ignore[arg-type]
    return controller, controller.ocp(0.5, q, dq, paper_ramp)


@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"u_min": -0.02, "u_max": 0.02},
        {"tip_target": (0.03, 0.14)},
        {
            "tip_target": (0.045, 0.135),
            "u_min": 0.0,
            "u_max": 0.15,
            "obstacles": [("circle", (0.025, 0.141), 0.004)],
        },
    ],
    ids=["curvature", "curvature-box", "tip", "tip-box-obstacle"],
)
def test_optimal_costs_agree(settings: dict[str, object]) -> None:
    controller, ocp = _frozen_problem(**settings)
    ours = controller.solve_converged(ocp, max_iter=100, tol=1e-10)
    # "max_iter": the SQP's step test (1e-10) was not met in 100 iterations; the cost is
    # still compared: that is the criterion.
    assert ours.status in ("converged", "max_iter"), ours
    baseline = CasadiOcp(ocp).solve(ocp)
    assert baseline.success, baseline.status
    np.testing.assert_allclose(ours.cost, baseline.cost, rtol=1e-4)
    # The same problem: softmpc's cost of IPOPT's optimum is IPOPT's objective, and the
    # optimum keeps softmpc's constraints.
    np.testing.assert_allclose(ocp_cost(ocp, baseline.X, baseline.U), baseline.cost, rtol=1e-12)
    if ocp.n_constraints:
        assert ocp_constraints(ocp, baseline.X).min() >= -1e-7  # IPOPT's tolerance


def test_baseline_refuses_an_actuated_plant() -> None:
    plant = Plant(CurvatureDynamics(PAPER_ARM), finger_chambers(0.02))
    controller = NonlinearMPC(plant, dt=1e-3)
    ocp = controller.ocp(0.0, np.zeros(2), np.zeros(2), paper_ramp)
    with pytest.raises(InvalidParameterError, match=r"torque-input plant.*PressureLag"):
        CasadiOcp(ocp)
