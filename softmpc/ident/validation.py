"""The fitted model over whole records: its curves and the NRMSE of the training part and
the held-out part (a free-running prediction from the record's initial state)."""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize

from softmpc.errors import SimulationDiverged
from softmpc.ident.data import Record
from softmpc.ident.initial_state import InitialState, memory
from softmpc.ident.problem import MIN_MEMORY_SAMPLES, Problem
from softmpc.ident.replay import simulate_record
from softmpc.ident.result import Curve

__all__ = ["validate"]


def validate(
    problem: Problem,
    theta: np.ndarray,
    states: list[InitialState],
    records: list[Record],
    splits: list[int],
    held_out: list[Record],
) -> tuple[list[Curve], dict[str, np.ndarray]]:
    """The fitted model run over every record (training part and held-out rest), each
    from its first stretch's initial state (a held-out record's estimated from its
    start with the parameters fixed, or set by the mode)."""
    plant, offset, delay = problem.model(theta)
    starts = {
        (s.source, float(s.t[0])): state for s, state in zip(problem.stretches, states, strict=True)
    }
    curves = []
    entries = [*zip(records, splits, strict=True), *((h, 0) for h in held_out)]
    for record, split in entries:
        state = starts.get((record.source, float(record.t[0])))
        if state is None:
            state = _held_out_state(problem, theta, record)
        try:
            q_model = simulate_record(
                plant, record, offset, delay, state, max_wall_time=problem.remaining()
            )
        except SimulationDiverged:
            q_model = np.full_like(record.q, np.nan)
        curves.append(Curve(record.source, record.t, record.q, q_model, split))
    nrmse = {"training": _nrmse([(c.q_measured[: c.split], c.q_model[: c.split]) for c in curves])}
    tails = [(c.q_measured[c.split :], c.q_model[c.split :]) for c in curves]
    if any(t[0].shape[0] > 0 for t in tails):
        nrmse["validation"] = _nrmse(tails)
    return curves, nrmse


def _held_out_state(problem: Problem, theta: np.ndarray, record: Record) -> InitialState:
    """A held-out record's initial state: set by the mode, or estimated with θ fixed from
    its start, the initial state's memory (:func:`~softmpc.ident.initial_state.memory`)."""
    arm, _, _ = problem.parametrisation.build(theta)
    length = memory(arm)
    count = record.t.shape[0] if not math.isfinite(length) else math.ceil(length / record.period)
    prefix = record.part(0, min(record.t.shape[0], max(count, MIN_MEMORY_SAMPLES)))
    local = Problem(
        problem.parametrisation,
        [prefix],
        problem.backend,
        problem.states.mode,
        problem.remaining(),
        problem.jacobian_method,
    )
    if local.states.size == 0:
        return local.states.fixed[0]
    p = local.p

    def residuals(xi: np.ndarray) -> np.ndarray:
        return local.residuals(np.concatenate((theta, xi)))

    def jacobian(xi: np.ndarray) -> np.ndarray:
        x = np.concatenate((theta, xi))
        J = local.jacobian(x, local.residuals(x), local.bounds()[1], columns=range(p, local.width))
        return J[:, p:]

    res = scipy.optimize.least_squares(
        residuals, local.states.start(), jac=jacobian, method="trf", max_nfev=10
    )
    return local.states.state(res.x, 0)


def _nrmse(pairs: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """RMSE / standard deviation of the measurement, per segment, over all pairs."""
    pairs = [(a, b) for a, b in pairs if a.shape[0] > 0]
    measured = np.vstack([a for a, _ in pairs])
    model = np.vstack([b for _, b in pairs])
    rmse = np.sqrt(np.mean((model - measured) ** 2, axis=0))
    spread = np.maximum(np.std(measured, axis=0), 1e-12)
    result: np.ndarray = rmse / spread
    return result
