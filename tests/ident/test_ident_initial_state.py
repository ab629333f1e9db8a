"""softmpc.fit on records that start with a step (issue 23): the initial state estimated with
the parameters, the other modes, and the consistency check that says when to distrust a fit."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import softmpc
from softmpc.errors import ConsistencyWarning, InvalidParameterError, SoftMPCWarning
from softmpc.ident import Record, fit
from softmpc.ident.data import as_records
from softmpc.ident.excite import excite
from softmpc.ident.initial_state import INITIAL_WINDOW, InitialState, at_rest, from_data
from softmpc.ident.replay import replay_plant, simulate_record

PAPER = softmpc.PAPER_ARM
ISSUE = PAPER.scaled(stiffness=1.25, damping=0.8, mass=1.15)
"""Issue 23's arm: the paper's with stiffness × 1.25, damping × 0.8, mass × 1.15."""

NAMES = ("stiffness", "damping", "mass")


def _truth(arm: softmpc.SoftArm) -> dict[str, float]:
    return {f"{k}{i + 1}": getattr(s, k) for k in NAMES for i, s in enumerate(arm.segments)}


def step_start(arm: softmpc.SoftArm, t_final: float, seed: int) -> Record:
    """The paper's PID (kp 4, ki 1, kd 0) around a multisine that starts at 0.25 rad while
    the arm starts straight and at rest: the record starts with a step; σ = 1e-3 rad, as
    the CSV ``t,q1,q2,tau1,tau2`` holds it (no measured rates)."""
    run = excite(
        arm,
        "multisine",
        t_final,
        noise=1e-3,
        seed=seed,
        controller="pid",
        offset=0.25,
        amplitude=0.2,
        fade_in=0.0,
    )
    return Record(run.t, run.q, run.tau, source="step.csv")


@pytest.fixture(scope="module")
def issue_record() -> Record:
    """4 s of issue 23's case at 1 kHz."""
    return step_start(ISSUE, 4.0, seed=0)


def test_the_record_starts_with_a_step_that_the_true_arm_explains(issue_record) -> None:
    """The arm moves 0.24 rad in the first period; replayed from rest, the true arm explains
    the record to the noise, and the quadratic through the first samples does not."""
    q = issue_record.q
    assert abs(q[1, 1] - q[0, 1]) > 0.2
    (record,) = as_records(issue_record, PAPER)
    rest = InitialState(np.zeros(2), np.zeros(2), np.zeros(0))
    replay = simulate_record(replay_plant(ISSUE), record, np.zeros(2), 0.0, rest)
    np.testing.assert_allclose(np.sqrt(np.mean((replay - record.q) ** 2)), 1e-3, rtol=0.05)
    _, dq0 = from_data(record)
    assert np.max(np.abs(dq0)) > 10.0  # rad/s: the quadratic sees the step as a rate


@pytest.mark.timeout(300)
def test_a_record_that_starts_with_a_step_is_fitted_without_bias(issue_record) -> None:
    """Every parameter within 5 % with the truth inside its 95 % interval, the residual at
    the noise and the fit reported as consistent (today's quadratic start failed this)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", SoftMPCWarning)
        result = fit(issue_record, PAPER, NAMES)
    for label, value in _truth(ISSUE).items():
        np.testing.assert_allclose(result.values[label], value, rtol=0.05, err_msg=label)
        lo, hi = result.intervals[label]
        assert lo <= value <= hi, (label, value, lo, hi)
    np.testing.assert_allclose(result.rms_residual, 1e-3, rtol=0.05)
    assert result.reliable
    assert result.initial_state == "estimate"
    state = result.initial_states[0]
    np.testing.assert_allclose(state["q0"], 0.0, atol=3e-3)  # the arm started straight
    assert result.consistency is not None
    assert result.consistency.ratio < 1.1


@pytest.mark.timeout(300)
def test_the_quadratic_start_is_biased_and_the_check_says_so(issue_record) -> None:
    """initial_state="data" (the old behaviour): the parameters move away from the truth
    beyond their intervals, and the consistency check names the start and the remedy."""
    with pytest.warns(ConsistencyWarning) as caught:
        result = fit(issue_record, PAPER, NAMES, initial_state="data")
    issued = [str(w.message) for w in caught]
    assert any("concentrated at the start of the record" in m for m in issued), issued
    assert any("throughout the data" in m for m in issued), issued
    truth = _truth(ISSUE)
    outside = [k for k, (lo, hi) in result.intervals.items() if not lo <= truth[k] <= hi]
    assert len(outside) >= 3, result.values
    assert not result.reliable
    assert result.consistency is not None
    assert result.consistency.ratio > 1.5
    (note,) = [n for n in result.consistency.notes if "start" in n]
    assert "--initial-state estimate" in note
    (region,) = [r for r in result.consistency.regions if r.where == "start"]
    assert region.start == 0.0
    assert region.end < 1.0


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_repeat_study_of_step_starts_holds_the_truth_in_90_percent_of_intervals() -> None:
    """12 seeded records that start with a step (factors drawn in [0.8, 1.25]): at least
    90 % of the 95 % intervals hold the true value."""
    inside, total = 0, 0
    for seed in range(1, 13):
        factors = np.random.default_rng(seed).uniform(0.8, 1.25, 3)
        true = PAPER.scaled(**dict(zip(NAMES, factors, strict=True)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SoftMPCWarning)
            result = fit(step_start(true, 1.5, seed), PAPER, NAMES, validation=0.0)
        for label, value in _truth(true).items():
            lo, hi = result.intervals[label]
            inside += lo <= value <= hi
            total += 1
    assert inside >= 0.9 * total, f"{inside}/{total}"


@pytest.mark.timeout(300)
def test_the_check_warns_on_a_missing_mass_and_not_on_the_right_model() -> None:
    """The same 2 s of steps fitted for stiffness and damping: with the true masses the
    residual is the noise; with the masses 30 % low (not fitted) it is not, and the
    warning says the intervals are unreliable."""
    true = PAPER.scaled(stiffness=1.2, damping=0.9, mass=1.1)
    data = excite(true, "steps", 2.0, seed=4)
    right = PAPER.scaled(mass=1.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SoftMPCWarning)
        good = fit(data, right, ("stiffness", "damping"))
    assert good.reliable
    assert good.consistency is not None
    assert good.consistency.ratio < 1.1
    wrong = PAPER.scaled(mass=0.77)
    with pytest.warns(ConsistencyWarning, match="intervals are unreliable") as caught:
        bad = fit(data, wrong, ("stiffness", "damping"))
    assert not bad.reliable
    assert bad.consistency is not None
    assert bad.consistency.ratio > 1.5
    assert any("a parameter that is not fitted, e.g. a mass" in str(w.message) for w in caught)


def test_rest_takes_the_first_sample_of_a_record_that_moves_at_once() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(50) * 1e-3
    still = np.zeros((50, 2)) + 1e-3 * rng.standard_normal((50, 2))
    record = Record(t, still.copy(), np.zeros((50, 2)))
    q0, dq0 = at_rest(record)
    np.testing.assert_allclose(q0, still[:INITIAL_WINDOW].mean(axis=0))
    np.testing.assert_array_equal(dq0, 0.0)
    moving = still.copy()
    moving[1:] += 0.2  # a step after the first sample
    q0, _ = at_rest(Record(t, moving, np.zeros((50, 2))))
    np.testing.assert_array_equal(q0, moving[0])


def test_each_mode_fits_with_multiple_shooting_and_an_unknown_mode_is_refused() -> None:
    data = excite(PAPER.scaled(stiffness=1.2), "steps", 1.5, noise=1e-3, seed=2)
    for mode in ("estimate", "rest", "data"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConsistencyWarning)
            result = fit(data, PAPER, ("stiffness:shared",), shooting=0.5, initial_state=mode)
        np.testing.assert_allclose(result.values["stiffness:shared"], 1.2, rtol=0.01)
        assert len(result.initial_states) == 3
        assert all(s["estimated"] == (mode == "estimate") for s in result.initial_states)
        if mode == "estimate":
            assert not caught, [str(w.message) for w in caught]
            assert result.reliable
        elif mode == "rest":  # the intervals start mid-motion: not at rest
            assert any("at the start of" in str(w.message) for w in caught)
    with pytest.raises(InvalidParameterError, match="initial_state must be one of estimate"):
        fit(data, PAPER, ("stiffness:shared",), initial_state="guess")
