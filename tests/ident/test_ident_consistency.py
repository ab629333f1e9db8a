"""softmpc.ident.consistency: the noise estimated from the data alone, and where a residual
that the noise does not explain is (synthetic residuals of known shape)."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc.ident import Record
from softmpc.ident.consistency import RATIO_LIMIT, check_consistency, noise_level

N = 4000
T = np.arange(N) * 1e-3


def _motion(rng: np.random.Generator, sigma: float) -> np.ndarray:
    """A bending motion with a step at 1 s and fast tones, plus white noise of σ."""
    q = np.column_stack(
        [0.3 * np.sin(2 * np.pi * 3.0 * T) + 0.2 * (T > 1.0), 0.2 * np.cos(2 * np.pi * 5.0 * T)]
    )
    return q + sigma * rng.standard_normal(q.shape)


@pytest.mark.parametrize("sigma", [1e-4, 1e-3, 5e-3])
def test_noise_level_from_differences_ignores_the_motion_and_its_steps(rng, sigma) -> None:
    np.testing.assert_allclose(noise_level([_motion(rng, sigma)]), sigma, rtol=0.05)


def test_noise_level_pools_parts_without_differencing_across_them(rng) -> None:
    a, b = _motion(rng, 1e-3), _motion(rng, 1e-3) + 1.0  # a jump between the parts
    np.testing.assert_allclose(noise_level([a[:2000], b[2000:]]), 1e-3, rtol=0.05)
    np.testing.assert_array_equal(noise_level([a[:3]]), 0.0)  # no third difference


def _check(q: np.ndarray, r: np.ndarray, **options):
    record = Record(T[: q.shape[0]], q, np.zeros_like(q), source="log.csv")
    return check_consistency([record], [r], initial_state="estimate", memory=0.5, **options)


def test_white_residual_at_the_noise_is_consistent(rng) -> None:
    q = _motion(rng, 1e-3)
    check = _check(q, 1e-3 * rng.standard_normal(q.shape))
    assert check.reliable, check.notes
    assert check.regions == ()
    np.testing.assert_allclose(check.rms, 1e-3, rtol=0.05)
    assert check.ratio < 1.1


@pytest.mark.parametrize(
    ("where", "span", "phrase"),
    [
        ("start", slice(0, 100), "at the start of the record"),
        ("middle", slice(2000, 2150), "in the middle: log.csv t = 2-2.199 s"),
        ("end", slice(3850, 4000), "at the end: log.csv t = 3.8-3.999 s"),
    ],
)
def test_a_burst_is_located_and_named(rng, where, span, phrase) -> None:
    q = _motion(rng, 1e-3)
    r = 1e-3 * rng.standard_normal(q.shape)
    r[span] += 0.02 * np.exp(-np.arange(span.stop - span.start) / 50.0)[:, None]
    check = _check(q, r)
    assert not check.reliable
    assert [region.where for region in check.regions] == [where]
    (note,) = check.notes
    assert phrase in note
    assert "intervals are unreliable" in note
    cause = "initial state" if where == "start" else "a model error that shows where"
    assert cause in note


def test_a_residual_high_everywhere_is_not_concentrated_anywhere(rng) -> None:
    q = _motion(rng, 1e-3)
    r = 2e-3 * rng.standard_normal(q.shape) + 2e-3 * np.sin(2 * np.pi * 3.0 * T)[:, None]
    check = _check(q, r)
    assert check.regions == ()
    (note,) = check.notes
    assert "throughout the data" in note
    assert "a parameter that is not fitted" in note
    assert check.ratio > RATIO_LIMIT


def test_noise_free_data_pass_below_the_resolution() -> None:
    q = _motion(np.random.default_rng(0), 0.0)
    check = _check(q, 1e-7 * np.sin(2 * np.pi * T)[:, None] * np.ones((1, 2)))
    assert check.reliable, check.notes


def test_shooting_intervals_that_start_off_are_counted(rng) -> None:
    q = _motion(rng, 1e-3)
    parts, residuals = [], []
    for a in range(0, N, 500):
        part = Record(T[a : a + 500], q[a : a + 500], np.zeros((500, 2)), source="log.csv")
        r = 1e-3 * rng.standard_normal((500, 2))
        if a < 3000:
            r[:30] += 0.02
        parts.append(part)
        residuals.append(r)
    check = check_consistency(parts, residuals, initial_state="data", memory=0.5, shooting=True)
    (note,) = check.notes
    assert "at the start of 6 of the 8 shooting intervals" in note
    assert "--initial-state estimate" in note
    assert check.to_dict()["regions"][0]["shooting_interval"] is True
