"""A result's motion as the viewer plays it (softmpc.viz.trajectory.ReplayTrajectory)."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest
from viz_helpers import ARM, make_result

from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.viz.trajectory import ReplayTrajectory


def test_from_result_rejects_bad_results() -> None:
    good = make_result(duration=0.1)
    with pytest.raises(SoftMPCTypeError, match="result must have attribute 'q'"):
        ReplayTrajectory.from_result(types.SimpleNamespace(t=good.t), ARM)
    with pytest.raises(ShapeError, match=r"result.q must have shape \(101, 2\), got \(101, 3\)"):
        ReplayTrajectory.from_result(types.SimpleNamespace(t=good.t, q=np.zeros((101, 3))), ARM)
    with pytest.raises(ShapeError, match=r"result.q_ref must have shape \(101, 2\)"):
        ReplayTrajectory.from_result(
            types.SimpleNamespace(t=good.t, q=good.q, q_ref=good.q[:-1]), ARM
        )
    t_bad = good.t.copy()
    t_bad[50] = t_bad[49]
    with pytest.raises(InvalidParameterError, match=r"strictly increasing, got t\[49\]"):
        ReplayTrajectory.from_result(types.SimpleNamespace(t=t_bad, q=good.q), ARM)
    with pytest.raises(InvalidParameterError, match="at least 2 samples"):
        ReplayTrajectory.from_result(types.SimpleNamespace(t=good.t[:1], q=good.q[:1]), ARM)


def test_a_result_without_reference_has_none() -> None:
    good = make_result(duration=0.1)
    trajectory = ReplayTrajectory.from_result(types.SimpleNamespace(t=good.t, q=good.q), ARM)
    assert trajectory.q_ref is None
    assert trajectory.resampled(30.0)[2] is None


@pytest.mark.parametrize(("duration", "fps"), [(3.0, 30.0), (0.25, 30.0), (1.0, 7.0)])
def test_resampled_spans_the_result_at_most_one_frame_period_apart(
    duration: float, fps: float
) -> None:
    result = make_result(duration=duration)
    trajectory = ReplayTrajectory.from_result(result, ARM)
    times, q, q_ref = trajectory.resampled(fps)
    assert times.shape == (math.ceil(duration * fps - 1e-9) + 1,)
    np.testing.assert_allclose([times[0], times[-1]], [0.0, duration], atol=1e-12)
    assert np.max(np.diff(times)) <= 1.0 / fps + 1e-12
    np.testing.assert_allclose(np.diff(times), np.diff(times)[0], rtol=1e-9)  # evenly spaced
    for i in range(ARM.n_segments):
        np.testing.assert_allclose(q[:, i], np.interp(times, result.t, result.q[:, i]), atol=0)
        np.testing.assert_allclose(
            q_ref[:, i], np.interp(times, result.t, result.q_ref[:, i]), atol=0
        )
    np.testing.assert_allclose(q[-1], result.q[-1], atol=1e-15)  # the last sample is kept
