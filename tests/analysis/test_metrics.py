"""Tests of compute_metrics on a synthetic SimulationResult with known errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from softmpc import SimulationResult, compute_metrics
from softmpc.errors import InvalidParameterError, SoftMPCTypeError


def synthetic(objective: bool = False) -> SimulationResult:
    """Two segments over 1 s at 1 ms: segment 1 steps 0 -> 1 rad with a known overshoot,
    segment 2 sits at 0.5 + 0.01 sin(...) against a constant 0.5 reference."""
    t = np.arange(1001) * 1e-3
    q_ref = np.column_stack([np.ones_like(t), np.full_like(t, 0.5)])
    q1 = np.ones_like(t)
    q1[:100] = np.linspace(0.0, 1.2, 100)  # rises to 1.2 at t = 0.099 s (20 % overshoot)
    q1[100:300] = np.linspace(1.2, 1.01, 200)  # back inside a 2 % band at t = 0.299 s
    q1[300:] = 1.01
    q2 = 0.5 + 0.01 * np.sin(2.0 * np.pi * 5.0 * t)
    q = np.column_stack([q1, q2])
    tau = np.column_stack([np.linspace(0.0, -3.0, 1001), np.full_like(t, 0.25)])
    tip = np.column_stack([np.full_like(t, 0.011), np.full_like(t, 0.140)])
    tip_ref = np.column_stack([np.full_like(t, 0.010), np.full_like(t, 0.142)])
    times = np.full(1000, 20e-6)
    times[-5:] = 80e-6  # the slow 0.5 % of the calls
    return SimulationResult(
        t=t,
        q=q,
        dq=np.zeros_like(q),
        q_ref=q_ref,
        tau=tau,
        tip=tip,
        tip_ref=tip_ref,
        objective=np.ones_like(t) if objective else None,
        controller_time=times,
        control_dt=1e-3,
        physics_dt=1e-4,
    )


def test_known_errors() -> None:
    m = compute_metrics(synthetic())
    np.testing.assert_allclose(m["tip_error_final_mm"], [1.0, 2.0], rtol=1e-12)
    # q2(1 s) = 0.5 + 0.01 sin(10π) = 0.5 (to rounding).
    np.testing.assert_allclose(m["curvature_error_final_rad"], [0.01, 0.0], atol=1e-15)
    np.testing.assert_allclose(m["tau_max_abs"], [3.0, 0.25], rtol=1e-15)
    # Segment 2's error is a sine of amplitude 0.01 over 5 whole periods: RMS 0.01/√2.
    q_err1 = synthetic().q[:, 0] - 1.0
    rms1 = float(np.sqrt(np.mean(q_err1**2)))
    np.testing.assert_allclose(
        m["curvature_error_rms_per_segment_rad"], [rms1, 0.01 / np.sqrt(2.0)], rtol=1e-3
    )
    np.testing.assert_allclose(
        m["curvature_error_rms_rad"], np.sqrt((rms1**2 + 0.01**2 / 2.0) / 2.0), rtol=1e-3
    )


def test_overshoot_and_settling() -> None:
    m = compute_metrics(synthetic(), settle_band=0.02)
    np.testing.assert_allclose(m["overshoot_rad"][0], 0.2, rtol=1e-12)
    np.testing.assert_allclose(m["overshoot_percent"][0], 20.0, rtol=1e-12)
    # 2 % of the 1 rad step: |q1 - 1| <= 0.02 from the first sample where the descent
    # 1.2 -> 1.01 over samples 100..299 passes 1.02.
    descent = np.linspace(1.2, 1.01, 200)
    first_inside = 100 + int(np.argmax(descent <= 1.02))
    np.testing.assert_allclose(m["settling_time_s"][0], first_inside * 1e-3, rtol=1e-12)
    # A wider band is reached earlier; a band tighter than the final 0.01 error never.
    assert (
        compute_metrics(synthetic(), settle_band=0.05)["settling_time_s"][0] < first_inside * 1e-3
    )
    assert compute_metrics(synthetic(), settle_band=0.005)["settling_time_s"][0] is None
    # Segment 2 starts at its final reference: no step, so no overshoot % or settling time.
    assert m["overshoot_percent"][1] is None
    assert m["settling_time_s"][1] is None
    assert m["settle_band"] == 0.02


def test_controller_time_statistics() -> None:
    m = compute_metrics(synthetic())
    np.testing.assert_allclose(m["controller_time_median_us"], 20.0, rtol=1e-12)
    # The 99th percentile lies among the 20 µs calls (only 0.5 % are slow).
    np.testing.assert_allclose(m["controller_time_p99_us"], 20.0, rtol=1e-12)
    times = synthetic().controller_time
    np.testing.assert_allclose(
        m["controller_time_p99_us"], np.percentile(times, 99.0) * 1e6, rtol=1e-12
    )


def test_result_is_json_ready() -> None:
    m = compute_metrics(synthetic(objective=True))
    again = json.loads(json.dumps(m))
    assert again == m
    assert m["physics_dt_s"] == 1e-4
    assert m["t_final_s"] == 1.0


def test_invalid_arguments() -> None:
    with pytest.raises(InvalidParameterError, match=r"settle_band must be > 0, got 0.0"):
        compute_metrics(synthetic(), settle_band=0.0)
    with pytest.raises(SoftMPCTypeError, match=r"result must be a SimulationResult, got dict"):
        compute_metrics({})  # type: ignore[arg-type]
