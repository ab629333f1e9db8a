"""simulate's loop run whole in the compiled core, when every part of it is compiled.

:func:`softmpc.simulate` takes this loop when the plant is advanced by the compiled core
with the ideal torque input (u = τ: no actuator state, no delay line, no rigid joints), the
integrator is exprb43 or DP5 on its compiled fast path, there is no tip force, no
estimator and no actuator-state feedback, and the controller gives a compiled law
(``loop_law``: :class:`~softmpc.AnalyticMPC`, :class:`~softmpc.PID`,
:class:`~softmpc.ComputedTorque` on the compiled core, see
:mod:`softmpc.controllers.compiled`). The reference is then sampled ahead, on the times
the controllers would sample it, and the core steps the law and advances the plant over
every period (``softmpc/model/_core/closed_loop.hpp``), recording into the loop's arrays,
in chunks of :attr:`~softmpc.sim.budget.Projection.CHECK_EVERY` periods so that the
wall-time budget is watched as the Python loop watches it. Anything else, or a period that
fails in the core (a divergence, a law that cannot step), and :func:`softmpc.simulate`
runs its own loop, from the start, which raises its error: the two loops give the same
result (tests/sim/test_compiled_loop.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softmpc.controllers.base import Reference
from softmpc.controllers.compiled import LoopLaw, grid_samples
from softmpc.model.plant import Plant
from softmpc.sim.budget import Projection
from softmpc.sim.integrators.base import DQ_BOUND, Q_BOUND, Integrator
from softmpc.sim.integrators.dp5 import DormandPrince5
from softmpc.sim.integrators.exprb43 import MAX_SUBSTEPS, TOLERANCE, Exprb43
from softmpc.sim.session import PlantSession

__all__ = ["run_compiled"]


def _compiled_parts(
    plant: Plant, controller: object, reference: Reference, stepper: Integrator, times: np.ndarray
) -> tuple[Any, LoopLaw, np.ndarray] | None:
    """(the plant's compiled parts, the controller's law, q_d at the step times), or None
    when the loop is not compiled whole (module docstring)."""
    if not plant.ideal_torque or plant.n_rigid or plant.delay:
        return None
    if not isinstance(stepper, Exprb43 | DormandPrince5) or not stepper.fast_path:
        return None
    loop_law = getattr(controller, "loop_law", None)
    compiled = plant.compiled()
    if loop_law is None or compiled is None or compiled.actuator is not None:
        return None
    now = grid_samples(reference, times, plant.n)
    law = None if now is None else loop_law(reference, times, plant.n)
    if law is None or now is None:
        return None
    return compiled, law, now


def run_compiled(
    plant: Plant,
    controller: object,
    reference: Reference,
    session: PlantSession,
    log: Any,
    projection: Projection,
    periods: int,
) -> np.ndarray | None:
    """Run the loop's periods in the compiled core (module docstring) into ``log`` (the
    loop's recording) and return the final state, or None when the loop is not compiled
    whole or a period failed (then nothing of the session, the integrator or the
    controller is left changed but the controller's reset state).

    Raises:
        RunTooLongError: from ``projection``, as the Python loop raises it.
    """
    stepper: Any = session.integrator
    dt = session.control_dt
    times = np.arange(periods) * dt  # t_k = k Δt, as the loop computes it
    parts = _compiled_parts(plant, controller, reference, stepper, times)
    if parts is None:
        return None
    (core, _, branches), law, now = parts
    from softmpc.model.backends.compiled import LoopStatus, run_closed_loop

    exprb43 = isinstance(stepper, Exprb43)
    coarse = stepper.coarse_substeps if exprb43 else stepper.substeps
    substeps = stepper.substeps
    x = session.x.copy()
    every = log.every
    objective = log.objective = np.empty(log.t.shape[0]) if law.objective else None
    chunk = Projection.CHECK_EVERY
    for k0 in range(0, periods, chunk):
        k1 = min(k0 + chunk, periods)
        status, _, _, substeps, applied, last_x, last_objective = run_closed_loop(
            core, law.law, x, k0, k1, law.rows, log.q, log.dq, log.z, log.u,
            log.controller_time, objective, every, exprb43, stepper.control_dt, coarse,
            substeps, TOLERANCE, MAX_SUBSTEPS, Q_BOUND, DQ_BOUND, branches,
        )  # fmt: skip
        if status != LoopStatus.OK:
            log.objective = None
            controller.reset()  # type: ignore[attr-defined]  # a controller: it has reset()
            return None
        projection.check(k1, (k1 - 1) * dt + dt)
    n = plant.n
    law.finished(last_x[:n].copy(), last_x[n : 2 * n].copy(), last_objective)
    recorded = slice(0, log.t.shape[0] - 1)
    log.q_ref[recorded] = now[::every]
    log.tau[recorded] = log.u[recorded]  # the ideal torque: τ = u as issued
    stepper.substeps = substeps
    session.x, session.applied, session.periods = x, applied, periods
    return x
