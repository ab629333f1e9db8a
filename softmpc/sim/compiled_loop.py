"""simulate's loop run whole in the compiled core, when every part of it is compiled.

:func:`softmpc.simulate` takes this loop when the plant is advanced by the compiled core
with the ideal torque input (u = τ: no actuator state, no delay line, no rigid joints), the
integrator is exprb43 or DP5 on its compiled fast path, there is no environment (contact),
no tip force, no estimator and no actuator-state feedback, and the controller gives a
compiled law (``loop_law``: :class:`~softmpc.AnalyticMPC`, :class:`~softmpc.PID`,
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

from typing import Any, cast

import numpy as np

from softmpc.controllers.base import Reference
from softmpc.controllers.compiled import LoopLaw, grid_samples
from softmpc.model.plant import Plant
from softmpc.sim.budget import Projection
from softmpc.sim.integrators.base import DQ_BOUND, Q_BOUND, Integrator
from softmpc.sim.integrators.dp5 import DormandPrince5
from softmpc.sim.integrators.exprb43 import MAX_SUBSTEPS, TOLERANCE, Exprb43
from softmpc.sim.session import PlantSession

__all__ = ["CompiledRun", "run_compiled"]


def _compiled_parts(
    plant: Plant, controller: object, reference: Reference, stepper: Integrator, times: np.ndarray
) -> tuple[Any, LoopLaw, np.ndarray] | None:
    """(the plant's compiled parts, the controller's law, q_d at the step times), or None
    when the loop is not compiled whole (module docstring)."""
    if not plant.ideal_torque or plant.n_rigid or plant.delay or plant.environment is not None:
        return None
    if not isinstance(stepper, Exprb43 | DormandPrince5) or not stepper.fast_path:
        return None
    loop_law = getattr(controller, "loop_law", None)
    compiled = plant.compiled()
    if loop_law is None or compiled is None or compiled.actuator is not None:
        return None
    if compiled.contacts is not None:  # the core's closed loop takes no contacts
        return None
    now = grid_samples(reference, times, plant.n)
    law = None if now is None else loop_law(reference, times, plant.n)
    if law is None or now is None:
        return None
    return compiled, law, now


class CompiledRun:
    """One run of the loop in the compiled core: its arguments of ``run_closed_loop`` period
    range by period range, what each range left, and the run's end written into the loop's
    recording (:func:`run_compiled` runs one; :func:`softmpc.sim.batched_loop.simulate_batch`
    runs many in one call of the core, ``run_closed_loops``).

    Made by :meth:`of`; the controller must have been reset.
    """

    def __init__(
        self,
        plant: Plant,
        controller: object,
        session: PlantSession,
        log: Any,
        periods: int,
        parts: tuple[Any, LoopLaw, np.ndarray],
    ) -> None:
        stepper: Any = session.integrator
        (self.core, _, self._branches, _), self.law, self._now = parts
        self.plant, self.controller, self.session, self.log = plant, controller, session, log
        self.periods = periods
        self._exprb43 = isinstance(stepper, Exprb43)
        self._coarse = stepper.coarse_substeps if self._exprb43 else stepper.substeps
        self._substeps = stepper.substeps
        self._x = session.x.copy()
        self._objective = np.empty(log.t.shape[0]) if self.law.objective else None
        self._last: tuple[np.ndarray, np.ndarray, float] | None = None

    @classmethod
    def of(
        cls,
        plant: Plant,
        controller: object,
        reference: Reference,
        session: PlantSession,
        log: Any,
        periods: int,
    ) -> CompiledRun | None:
        """The compiled run of the loop, or None when it is not compiled whole (module
        docstring)."""
        times = np.arange(periods) * session.control_dt  # t_k = k Δt, as the loop computes it
        stepper: Any = session.integrator
        parts = _compiled_parts(plant, controller, reference, stepper, times)
        return None if parts is None else cls(plant, controller, session, log, periods, parts)

    def arguments(self, k0: int, k1: int) -> tuple[Any, ...]:
        """``run_closed_loop``'s arguments for periods [k0, k1), k1 <= :attr:`periods`."""
        log, stepper = self.log, cast(Integrator, self.session.integrator)
        return (
            self.core, self.law.law, self._x, k0, k1, self.law.rows, log.q, log.dq, log.z,
            log.u, log.controller_time, self._objective, log.every, self._exprb43,
            stepper.control_dt, self._coarse, self._substeps, TOLERANCE, MAX_SUBSTEPS,
            Q_BOUND, DQ_BOUND, self._branches,
        )  # fmt: skip

    def advanced(self, outcome: tuple[Any, ...]) -> bool:
        """Take the outcome of ``run_closed_loop`` on :meth:`arguments`: True if its periods
        ran, else False, the controller reset (the run is then abandoned: nothing of the
        session, the integrator or the controller is left changed but its reset state)."""
        from softmpc.model.backends.compiled import LoopStatus

        status, _, _, self._substeps, applied, last_x, last_objective = outcome
        if status != LoopStatus.OK:
            self.controller.reset()  # type: ignore[attr-defined]  # a controller: it has reset()
            return False
        self._last = (applied, last_x, last_objective)
        return True

    def finish(self) -> np.ndarray:
        """Write the run's end into the recording, the controller, the integrator and the
        session, as the Python loop leaves them; returns the final state."""
        if self._last is None:
            raise RuntimeError("CompiledRun.finish before its periods ran")  # a caller's bug
        applied, last_x, last_objective = self._last
        n, log, every = self.plant.n, self.log, self.log.every
        self.law.finished(last_x[:n].copy(), last_x[n : 2 * n].copy(), last_objective)
        log.objective = self._objective
        recorded = slice(0, log.t.shape[0] - 1)
        log.q_ref[recorded] = self._now[::every]
        log.applied[recorded] = log.u[recorded]  # the ideal torque: applied as issued
        session = self.session
        stepper: Any = session.integrator  # exprb43 or DP5 (_compiled_parts)
        stepper.substeps = self._substeps
        session.x, session.applied, session.periods = self._x, applied, self.periods
        return self._x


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
    run = CompiledRun.of(plant, controller, reference, session, log, periods)
    if run is None:
        return None
    from softmpc.model.backends.compiled import run_closed_loop

    dt = session.control_dt
    chunk = Projection.CHECK_EVERY
    for k0 in range(0, periods, chunk):
        k1 = min(k0 + chunk, periods)
        if not run.advanced(run_closed_loop(*run.arguments(k0, k1))):
            return None
        projection.check(k1, (k1 - 1) * dt + dt)
    return run.finish()
