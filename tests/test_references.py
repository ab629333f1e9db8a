"""Tests of the reference trajectories (eqs. 50 and 52 and the general factories)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from softmpc import constant, paper_ramp, paper_sine, ramp, sine
from softmpc.errors import InvalidParameterError, NonFiniteError, ShapeError, SoftMPCTypeError
from softmpc.references import interpolated


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (0.0, (0.1, 0.1)),
        (0.5, (0.1, 0.1)),  # eq. (50): the hold includes t = 0.5
        (0.75, (0.25 * 0.25 + 0.1, 0.35 * 0.25 + 0.1)),
        (1.0, (0.225, 0.275)),
        (1.5, (0.35, 0.45)),  # end of the ramp: 0.25·1 + 0.1, 0.35·1 + 0.1
        (2.0, (0.35, 0.45)),
        (3.0, (0.35, 0.45)),
    ],
)
def test_paper_ramp_breakpoints(t: float, expected: tuple[float, float]) -> None:
    np.testing.assert_allclose(paper_ramp(t), expected, rtol=1e-15, atol=1e-15)


def test_paper_ramp_is_continuous_at_its_breakpoints() -> None:
    for t in (0.5, 1.5):
        np.testing.assert_allclose(paper_ramp(t - 1e-9), paper_ramp(t + 1e-9), atol=1e-9)


@pytest.mark.parametrize(
    ("t", "degrees"),
    [(0.0, 30.0), (0.125, 40.0), (0.25, 30.0), (0.375, 20.0), (0.5, 30.0), (1.125, 40.0)],
)
def test_paper_sine_values(t: float, degrees: float) -> None:
    # eq. (52): (30 + 10 sin(4πt)) π/180 on both segments; sin(4π·0.125) = 1.
    np.testing.assert_allclose(paper_sine(t), [math.radians(degrees)] * 2, rtol=1e-14, atol=1e-15)


def test_outputs_are_fresh_float_arrays() -> None:
    for reference in (paper_ramp, paper_sine, constant([0.1, 0.2])):
        first = reference(2.0)
        assert first.dtype == np.float64
        assert first.shape == (2,)
        first[:] = 99.0
        assert reference(2.0)[0] != 99.0


def test_general_ramp_any_n() -> None:
    r = ramp([0.0, 1.0, -1.0], [1.0, 1.0, 1.0], t_start=1.0, t_end=3.0)
    np.testing.assert_allclose(r(0.0), [0.0, 1.0, -1.0])
    np.testing.assert_allclose(r(2.0), [0.5, 1.0, 0.0])
    np.testing.assert_allclose(r(10.0), [1.0, 1.0, 1.0])


def test_general_sine_per_segment() -> None:
    s = sine(offset=[0.1, 0.2, 0.3], amplitude=0.05, frequency=0.5, phase=[0.0, math.pi / 2, 0.0])
    # At t = 0.5 s: 2π·0.5·0.5 = π/2.
    np.testing.assert_allclose(s(0.5), [0.15, 0.2, 0.35], atol=1e-15)
    one = sine(0.1, 0.1, 1.0)
    assert one(0.0).shape == (1,)


def test_constant_reference() -> None:
    c = constant([0.3, -0.1])
    np.testing.assert_allclose(c(0.0), [0.3, -0.1])
    np.testing.assert_allclose(c(1e6), [0.3, -0.1])


def test_interpolated_between_and_outside_samples() -> None:
    ref = interpolated([0.0, 1.0, 3.0], [[0.0, 1.0], [1.0, 1.0], [0.0, 0.0]])
    np.testing.assert_allclose(ref(-5.0), [0.0, 1.0])
    np.testing.assert_allclose(ref(0.25), [0.25, 1.0])
    np.testing.assert_allclose(ref(1.0), [1.0, 1.0])
    np.testing.assert_allclose(ref(2.0), [0.5, 0.5])
    np.testing.assert_allclose(ref(4.0), [0.0, 0.0])
    flat = interpolated([0.0, 2.0], [0.0, 1.0])
    np.testing.assert_allclose(flat(0.5), [0.25])


def test_interpolated_reproduces_the_paper_ramp() -> None:
    ref = interpolated([0.5, 1.5], [[0.1, 0.1], [0.35, 0.45]])
    for t in np.linspace(0.0, 3.0, 31):
        np.testing.assert_allclose(ref(t), paper_ramp(t), rtol=1e-14, atol=1e-15)


def test_references_pickle() -> None:
    for reference in (
        ramp([0.0], [1.0], 0.0, 1.0),
        sine(0.0, 1.0, 2.0, n=2),
        constant([1.0]),
        interpolated([0.0, 1.0], [0.0, 1.0]),
    ):
        again = pickle.loads(pickle.dumps(reference))
        np.testing.assert_array_equal(again(0.3), reference(0.3))


@pytest.mark.parametrize(
    ("build", "error", "match"),
    [
        (lambda: ramp([0.0, 0.0], [1.0], 0.0, 1.0), ShapeError, r"q_end must have shape \(2,\)"),
        (lambda: ramp([0.0], [1.0], 1.0, 1.0), InvalidParameterError, r"t_end must be > t_start"),
        (lambda: sine(0.0, 1.0, 0.0), InvalidParameterError, r"frequency must be > 0 \[Hz\]"),
        (
            lambda: sine([0.0, 0.0], [1.0, 1.0, 1.0], 1.0),
            ShapeError,
            r"offset .* \(3,\), got \(2,\)",
        ),
        (lambda: constant([np.nan]), NonFiniteError, r"q_d must be finite"),
        (lambda: interpolated([0.0, 0.0], [0.0, 1.0]), InvalidParameterError, r"increasing"),
        (lambda: interpolated([0.0, 1.0], [[0.0], [1.0], [2.0]]), ShapeError, r"\(2, n\)"),
        (lambda: interpolated([0.0, 1.0], [0.0, np.inf]), NonFiniteError, r"q_samples"),
    ],
)
def test_invalid_references(build: object, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        build()  # type: ignore[operator]


def test_time_must_be_a_real_number() -> None:
    with pytest.raises(SoftMPCTypeError, match=r"t must be a real number"):
        paper_ramp("1 s")  # type: ignore[arg-type]
    with pytest.raises(NonFiniteError, match=r"t must be finite"):
        paper_sine(float("nan"))


@pytest.mark.parametrize(
    "reference",
    [
        paper_ramp,
        paper_sine,
        constant([0.1, -0.2, 0.3]),
        ramp((0.0, 1.0), (2.0, -1.0), 0.25, 0.75),
        sine((0.1, 0.2), (0.3, 0.05), 3.0, (0.0, 1.0)),
        interpolated([0.0, 0.4, 1.0], [[0.0, 1.0], [0.5, -1.0], [0.25, 0.0]]),
        interpolated([0.3], [[0.2, 0.4]]),
    ],
    ids=["paper_ramp", "paper_sine", "constant", "ramp", "sine", "interpolated", "one_sample"],
)
def test_samples_are_the_calls_at_each_time(reference) -> None:
    # times before, at and between the breakpoints, and after them
    times = np.concatenate((np.linspace(-0.5, 2.0, 251), [0.25, 0.4, 0.5, 0.75, 1.0, 1.5]))
    expected = np.array([reference(t) for t in times])
    np.testing.assert_array_equal(reference.samples(times), expected)
