"""softmpc.fit: recovery of known parameters, the start-at-truth property, the bad-input rules."""

from __future__ import annotations

import dataclasses
import re
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc.errors import (
    ConsistencyWarning,
    DataError,
    FitError,
    IdentifiabilityWarning,
    InvalidParameterError,
    SoftMPCWarning,
)
from softmpc.ident import Record, fit, load_records
from softmpc.ident.excite import excitation, excite
from softmpc.ident.initial_state import InitialState
from softmpc.ident.parameters import parametrise
from softmpc.ident.replay import replay_plant, simulate_record

PAPER = softmpc.PAPER_ARM
FACTORS = {"stiffness": 1.3, "damping": 0.75, "mass": 1.2}
TRUE = PAPER.scaled(**FACTORS)


def _truth(arm: softmpc.SoftArm, names: tuple[str, ...]) -> dict[str, float]:
    return {f"{k}{i + 1}": getattr(s, k) for k in names for i, s in enumerate(arm.segments)}


@pytest.fixture(scope="module")
def clean() -> softmpc.SimulationResult:
    """2 s of noise-free steps data from the scaled paper arm."""
    return excite(TRUE, "steps", 2.0, noise=0.0, seed=3)


@pytest.fixture(scope="module")
def noisy() -> softmpc.SimulationResult:
    """The same with σ = 1e-3 rad."""
    return excite(TRUE, "steps", 2.0, noise=1e-3, seed=3)


@pytest.mark.timeout(300)
def test_recovers_scaled_paper_arm_from_nominal_within_5_percent() -> None:
    """The issue's target: 10 s at 1 kHz, σ = 1e-3 rad, six parameters from the nominal arm."""
    data = excite(TRUE, "steps", 10.0, noise=1e-3, seed=1)
    start = time.perf_counter()
    result = fit(data, PAPER, ("stiffness", "damping", "mass"))
    elapsed = time.perf_counter() - start
    truth = _truth(TRUE, ("stiffness", "damping", "mass"))
    for label, value in truth.items():
        np.testing.assert_allclose(result.values[label], value, rtol=0.05, err_msg=label)
    inside = [lo <= truth[k] <= hi for k, (lo, hi) in result.intervals.items()]
    assert sum(inside) >= 5, result.intervals
    assert result.nrmse["validation"].max() < 0.02
    print(f"6-parameter fit: {elapsed:.1f} s, {result.evaluations} evaluations")


@pytest.mark.parametrize(
    "names", [("stiffness", "damping", "mass"), ("stiffness:shared", "mass:shared", "offset")]
)
@pytest.mark.parametrize(
    ("jacobian", "rtol", "atol"),
    # fd replays through simulate, which made the data: the fit stays at the truth. The
    # sensitivity rollout's implicit midpoint rule is within 1e-6 rad of simulate's exprb43,
    # and that bias moves the clean fit by up to 2e-4 (mass1; offsets [N·m] by 4e-8), far
    # below a noisy fit's uncertainty (tests/ident/test_sensitivity_fit.py).
    [("fd", 1e-5, 1e-9), ("sensitivity", 5e-4, 1e-7)],
)
def test_fit_started_at_the_truth_stays_there(clean, names, jacobian, rtol, atol) -> None:
    result = fit(clean, TRUE, names, validation=0.0, jacobian=jacobian)
    for label, value in result.values.items():
        expected = result.initial[label]
        np.testing.assert_allclose(value, expected, rtol=rtol, atol=atol, err_msg=label)
    assert result.rms_residual < 1e-6


def test_noisy_fit_from_truth_stays_within_its_uncertainty(noisy) -> None:
    result = fit(noisy, TRUE, ("stiffness", "damping"), validation=0.0)
    for label, value in _truth(TRUE, ("stiffness", "damping")).items():
        assert abs(result.values[label] - value) < 4.0 * result.stderr[label], label
    np.testing.assert_allclose(result.rms_residual, 1e-3, rtol=0.05)  # the noise level


def test_shared_factor_recovered_and_applied_to_the_arm(clean) -> None:
    start = PAPER.scaled(mass=FACTORS["mass"])  # the masses known, the rest shared factors
    result = fit(clean, start, ("stiffness:shared", "damping:shared"), validation=0.0)
    np.testing.assert_allclose(result.values["stiffness:shared"], 1.3, rtol=1e-3)
    np.testing.assert_allclose(result.values["damping:shared"], 0.75, rtol=1e-3)
    np.testing.assert_allclose(result.arm.stiffness, TRUE.stiffness, rtol=1e-3)


def test_multiple_shooting_and_multi_start(clean) -> None:
    start = PAPER.scaled(mass=FACTORS["mass"], damping=FACTORS["damping"])
    result = fit(clean, start, ("stiffness:shared",), shooting=0.5, starts=2, validation=0.25)
    np.testing.assert_allclose(result.values["stiffness:shared"], 1.3, rtol=1e-3)
    assert len(result.starts) == 2
    assert set(result.nrmse) == {"training", "validation"}


def test_validation_file_and_correlation(clean, noisy) -> None:
    # the nominal damping is 25 % off and not fitted: the residual says so
    with pytest.warns(ConsistencyWarning, match="intervals are unreliable"):
        result = fit(noisy, PAPER, ("stiffness", "mass:shared"), validation=[clean])
    assert not result.reliable
    assert result.curves[-1].split == 0  # the held-out record is all validation
    np.testing.assert_allclose(np.diag(result.correlation), 1.0)
    np.testing.assert_allclose(result.correlation, result.correlation.T, atol=1e-12)
    lo, hi = result.intervals["stiffness1"]
    assert lo < result.values["stiffness1"] < hi


def test_quasi_static_record_warns_that_mass_is_not_identifiable() -> None:
    # Without gravity the masses act only through inertia, which a 0.05 Hz torque hardly
    # excites, while the stiffness sets every bending angle.
    weightless = dataclasses.replace(TRUE, gravity=(0.0, 0.0, 0.0))
    t = np.arange(2001) * 1e-3
    u = np.column_stack([0.01 * (1 - np.cos(2 * np.pi * 0.05 * t)), np.zeros_like(t)])
    q = excite_free(weightless, t, u)
    q += 1e-3 * np.random.default_rng(5).standard_normal((t.size, 2))
    record = Record(t, q, u)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        result = fit(record, weightless, ("stiffness", "mass"), validation=0.0)
    issued = [str(w.message) for w in caught if w.category is IdentifiabilityWarning]
    assert issued == result.warnings
    assert any(re.match(r"mass1 is not identifiable .* accelerate the arm", w) for w in issued)
    assert result.stderr["stiffness1"] < 0.01 * result.values["stiffness1"]
    assert result.reliable


def test_quasi_static_record_with_gravity_determines_nothing() -> None:
    """Gravity's torque on a slowly bent arm is proportional to the bending, as the
    stiffness's is: neither is determined, and the fit says it learned nothing."""
    t = np.arange(2001) * 1e-3
    u = np.column_stack([0.01 * (1 - np.cos(2 * np.pi * 0.05 * t)), np.zeros_like(t)])
    q = excite_free(TRUE, t, u) + 1e-3 * np.random.default_rng(5).standard_normal((t.size, 2))
    with pytest.raises(FitError, match=r"learned nothing from data: .*stiffness1 [0-9.]+ %"):
        fit(Record(t, q, u), TRUE, ("stiffness", "mass"), validation=0.0)


def excite_free(arm: softmpc.SoftArm, t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The open-loop curvature of ``arm`` from rest under the held input ``u`` (noise-free)."""
    n = arm.n_segments
    record = Record(t, np.zeros((t.shape[0], n)), u)
    rest = InitialState(np.zeros(n), np.zeros(n), np.zeros(0))
    return simulate_record(replay_plant(arm), record, np.zeros(u.shape[1]), 0.0, rest)


# data files


def test_csv_and_npz_load_what_the_result_saved(clean, tmp_path) -> None:
    csv, npz = clean.save_csv(tmp_path / "d.csv"), clean.save_npz(tmp_path / "d.npz")
    for path in (csv, npz):
        (record,) = load_records(path, PAPER)
        np.testing.assert_array_equal(record.t, clean.t)
        np.testing.assert_array_equal(record.q, clean.q)
        np.testing.assert_array_equal(record.u, clean.tau)
        assert record.dq is not None


def test_minimal_csv_and_extra_columns(tmp_path) -> None:
    path = tmp_path / "log.csv"
    path.write_text("time_ms,t,q1,q2,tau1,tau2\n0,0.0,0,0,0,0\n1,0.001,0,0,0,0\n2,0.002,0,0,0,0\n")
    (record,) = load_records(path, PAPER)
    assert record.dq is None
    assert record.q.shape == (3, 2)


def test_gap_splits_the_record_and_jitter_is_accepted(clean) -> None:
    keep = np.r_[0:800, 850:2001]
    t = clean.t[keep] + 1e-6 * np.sin(np.arange(keep.size))  # jitter of 0.1 % of a period
    parts = fit_records(Record(t, clean.q[keep], clean.tau[keep]))
    assert [p.t.shape[0] for p in parts] == [800, 1151]


def fit_records(record: Record) -> list[Record]:
    from softmpc.ident.data import as_records

    return as_records(record, PAPER)


def _write(tmp_path, text: str):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    return path


ROWS = "".join(f"{k * 1e-3},0,0,0,0\n" for k in range(50))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("t,q1,tau1,tau2\n" + "0,0,0,0\n" * 5, r"missing column\(s\) q2"),
        ("t,q1,q2,q3,tau1,tau2\n" + "0,0,0,0,0,0\n" * 5, "column q3 found, but the arm has 2"),
        ("t,q1,q2,tau1,tau2\n0,0,0,0,0\n0.001,0,0,0,0\n0.001,0,0,0,0\n", "strictly increasing"),
        ("t,q1,q2,tau1,tau2\n0,0,0,0,0\nnan,0,0,0,0\n0.002,0,0,0,0\n", "time must be finite"),
        ("t,q1,q2,tau1,tau2\n0,0,0,0,0\n0.001,nan,0,0,0\n0.002,0,0,0,0\n", r"q1 is not finite"),
        ("t,q1,q2,tau1,tau2\n0,0,0,0,0\n0.001,0,,0,0\n0.002,0,0,0,0\n", r"q2 is not finite"),
        ("t,q1,q2,tau1,tau2\n0,0,0,0,0\n0.001,x,0,0,0\n0.002,0,0,0,0\n", "expected a number"),
        (
            "t,q1,q2,tau1,tau2\n"
            + "".join(f"{k * 1e-3 + (k > 20) * 4e-4},0,0,0,0\n" for k in range(40)),
            "non-uniform sampling",
        ),
    ],
)
def test_bad_data_files_are_refused(tmp_path, text, match) -> None:
    with pytest.raises(DataError, match=match):
        fit(_write(tmp_path, text), PAPER)


def test_too_short_a_record_is_refused(tmp_path) -> None:
    path = _write(tmp_path, "t,q1,q2,tau1,tau2\n" + ROWS[: ROWS.index("0.005")])
    with pytest.raises(
        DataError, match="identifying 6 parameters and 4 initial-state values needs at least 64"
    ):
        fit(path, PAPER, validation=0.0)
    with pytest.raises(DataError, match="identifying 6 parameters needs at least 60 residuals"):
        fit(path, PAPER, validation=0.0, initial_state="data")


def test_missing_file_and_wrong_kind() -> None:
    with pytest.raises(DataError, match="data file not found"):
        fit("no/such.csv", PAPER)
    with pytest.raises(DataError, match="must be a file path, a Record"):
        fit(3.0, PAPER)


def test_unknown_parameter_names_the_closest() -> None:
    with pytest.raises(
        InvalidParameterError, match="unknown parameter 'stifness'; did you mean 'stiffness'"
    ):
        parametrise(PAPER, ("stifness",))
    with pytest.raises(InvalidParameterError, match="only qualifier is ':shared'"):
        parametrise(PAPER, ("mass:each",))
    with pytest.raises(InvalidParameterError, match="belongs to a PressureLag actuator"):
        parametrise(PAPER, ("tau_up",))
    with pytest.raises(InvalidParameterError, match="initial value must be > 0"):
        parametrise(PAPER, ("inertia",))


def test_bounds_that_exclude_the_initial_guess() -> None:
    with pytest.raises(
        InvalidParameterError, match=r"bounds of stiffness1 exclude its initial guess: 0.068"
    ):
        parametrise(PAPER, ("stiffness",), {"stiffness": (0.1, 0.2)})
    with pytest.raises(InvalidParameterError, match="0 < lower < upper"):
        parametrise(PAPER, ("mass",), {"mass": (0.0, 1.0)})


def test_fit_that_does_not_converge_says_so_with_its_cost(clean) -> None:
    with pytest.raises(FitError, match=r"did not converge.*final cost \d"):
        fit(clean, PAPER, ("stiffness", "damping", "mass"), max_evaluations=2)


def test_bad_options() -> None:
    with pytest.raises(InvalidParameterError, match="loss must be one of"):
        fit([], PAPER, loss="l2")
    with pytest.raises(InvalidParameterError, match="validation must be a fraction"):
        fit(
            Record(np.arange(100) * 1e-3, np.zeros((100, 2)), np.zeros((100, 2))),
            PAPER,
            validation=1.5,
        )


def test_excitation_signals_start_at_rest_and_differ_per_segment() -> None:
    for signal in ("chirp", "multisine", "steps"):
        ref = excitation(signal, 2, 3.0)
        np.testing.assert_allclose(ref(0.0), 0.0, atol=1e-15)
        samples = np.array([ref(t) for t in np.linspace(1.0, 3.0, 200)])
        assert np.std(samples[:, 0] - samples[:, 1]) > 0.01, signal
    with pytest.raises(InvalidParameterError, match="signal must be one of"):
        excitation("sweep", 2, 1.0)


def test_excite_adds_noise_of_the_given_level(clean, noisy) -> None:
    np.testing.assert_allclose(np.std(noisy.q - clean.q), 1e-3, rtol=0.05)
    np.testing.assert_array_equal(noisy.tau, clean.tau)


def test_no_warning_for_well_excited_data_and_the_right_model(noisy) -> None:
    start = PAPER.scaled(mass=FACTORS["mass"], damping=FACTORS["damping"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", SoftMPCWarning)
        result = fit(noisy, start, ("stiffness:shared",))
    assert result.reliable


@pytest.mark.timeout(300)
def test_pressure_lag_time_constants_and_delay_within_10_percent() -> None:
    finger = softmpc.load_arm(
        Path(__file__).resolve().parents[2] / "models" / "pneumatic_finger.toml"
    )
    lag = finger.actuator
    nominal = dataclasses.replace(finger, actuator=dataclasses.replace(lag, delay=0.005))
    true = dataclasses.replace(
        nominal, actuator=dataclasses.replace(lag, tau_up=0.036, tau_down=0.042, delay=0.008)
    )
    data = excite(true, "steps", 0.8, noise=1e-3, seed=2)
    result = fit(data, nominal, ("tau_up:shared", "tau_down:shared", "delay"), validation=0.0)
    np.testing.assert_allclose(result.values["tau_up:shared"], 1.2, rtol=0.1)
    np.testing.assert_allclose(result.values["tau_down:shared"], 0.84, rtol=0.1)
    np.testing.assert_allclose(result.values["delay"], 0.008, rtol=0.1)
    assert result.arm.actuator.delay == pytest.approx(0.008)  # whole sample periods


@pytest.mark.usefixtures("no_leftover_processes")
def test_parallel_jacobian_gives_the_same_fit(clean) -> None:
    start = PAPER.scaled(mass=FACTORS["mass"], damping=FACTORS["damping"])
    serial = fit(clean, start, ("stiffness",), validation=0.0)
    parallel = fit(clean, start, ("stiffness",), validation=0.0, workers=2)
    for label, value in serial.values.items():
        np.testing.assert_allclose(parallel.values[label], value, rtol=1e-12)
