"""The EKF's update per sample in the bench: what ``softmpc control --estimator ekf`` pays.

The paper's MPC runs the ramp on the arm whose stiffness is 1.2 × the model's (exact
state, :func:`softmpc.simulate`); its samples of q with σ = 1 mrad noise (seeded) and its
commands are then fed to an :class:`~softmpc.estimators.ExtendedKalmanFilter` adapting the
stiffness, one ``update`` per sample, each call timed (one BLAS thread, as the loop runs it).
The same run times one ``mass_matrix_and_bias`` of the arm at each sample: the ratio of the
two medians is the update's cost in evaluations of the dynamics, which a loaded machine
changes less than either figure.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from softmpc.bench.scenarios import CONTROL_DT
from softmpc.bench.settings import BenchSettings
from softmpc.bench.timing import time_steps
from softmpc.controllers.analytic_mpc import AnalyticMPC
from softmpc.estimators.ekf import ExtendedKalmanFilter
from softmpc.model.arm import PAPER_ARM
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.references import paper_ramp
from softmpc.sim.loop import simulate

__all__ = ["NOISE", "bench_estimation"]

NOISE = 1e-3
"""σ of the noise on the samples of q [rad] (the estimation study's)."""


def bench_estimation(settings: BenchSettings) -> dict[str, Any]:
    """The EKF's update (adapting the stiffness) and one ``mass_matrix_and_bias``, per sample.

    Returns:
        ``ekf_update`` and ``mass_matrix_and_bias``: :func:`time_steps` figures (median and
        p99 of single calls) over ``settings.controller_steps`` samples of the ramp (at
        most its length), and ``update_over_model`` (the ratio of their medians).
    """
    model = CurvatureDynamics(PAPER_ARM)
    run = simulate(
        CurvatureDynamics(PAPER_ARM.scaled(stiffness=1.2)),
        AnalyticMPC(model, dt=CONTROL_DT),
        paper_ramp,
        t_final=settings.scenario_time,
        control_dt=CONTROL_DT,
    )
    rng = np.random.default_rng(1)
    samples = run.q[:-1] + rng.normal(0.0, NOISE, run.q[:-1].shape)
    count = min(settings.controller_steps, samples.shape[0] - 2)
    ekf = ExtendedKalmanFilter(Plant(model), dt=CONTROL_DT, noise=NOISE, adapt="stiffness")
    with threadpool_limits(limits=1, user_api="blas"):
        ekf.update(samples[0])

        def update(k: int) -> object:
            return ekf.update(samples[k + 1], run.tau[k])

        figures = time_steps(update, count)
        evaluation = time_steps(
            lambda k: model.mass_matrix_and_bias(run.q[k + 1], run.dq[k + 1]), count
        )
    return {
        "ekf_update": figures,
        "mass_matrix_and_bias": evaluation,
        "update_over_model": figures["median_s"] / evaluation["median_s"],
    }
