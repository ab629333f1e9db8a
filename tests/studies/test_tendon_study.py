"""The tendon study: every controller through the tendon finger's cables, the hysteresis."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softmpc.io.arm_file import load_arm
from softmpc.model.actuators.tendons import Tendons
from softmpc.studies import reproduce
from softmpc.studies.tendons import finger_tendons, run_hysteresis

PNG = b"\x89PNG\r\n\x1a\n"
ROOT = Path(__file__).resolve().parents[2]


def test_the_tendons_are_the_finger_files() -> None:
    finger = load_arm(ROOT / "models" / "tendon_finger.toml").actuator
    assert isinstance(finger, Tendons)
    ours = finger_tendons(0.1)
    assert ours.offsets == finger.offsets
    np.testing.assert_array_equal(np.broadcast_to(ours.friction, (4,)), finger.friction)
    np.testing.assert_array_equal(np.broadcast_to(ours.tension_max, (4,)), finger.tension_max)


@pytest.mark.timeout(300)
def test_the_study_runs_through_the_registry(tmp_path: Path) -> None:
    """reproduce(studies=["tendons"]): every controller that drives tendons at each μ, the
    refusals named, the tensions in their box, the figures written."""
    report = reproduce(tmp_path / "out", t_final=0.2, studies=["tendons"], replays=False)
    names = sorted(p.name for p in report.files)
    assert names == ["metrics.json", "metrics.md", "tendons_hysteresis.png", "tendons_ramp.png"]
    for name in ("tendons_hysteresis.png", "tendons_ramp.png"):
        assert (tmp_path / "out" / name).read_bytes().startswith(PNG)
    doc = report.metrics["tendons"]
    assert doc["settings"]["frictions"] == [0.0, 0.1, 0.3]
    assert {"actuator-mpc", "mpc", "nonlinear-mpc", "pid"} <= set(doc["controllers"])
    assert set(doc["refused"]) == {"constrained-mpc", "pressure-pid"}
    for name, runs in doc["runs"].items():
        assert len(runs) == 3
        for summary in runs:
            assert summary["status"] == "ok", (name, summary["failure"])
            assert summary["tensions_within_limits"]
            assert min(summary["tension_min_N"]) >= 0.0
            assert summary["clipped_commands"] >= 0
    assert report.markdown.startswith("## Tendons: the ramp through four cables")
    assert "| ActuatorMPC | 0.1 |" in report.markdown
    assert "Not run (they refuse tendons)" in report.markdown


@pytest.mark.timeout(120)
def test_the_frictions_loop_width_does_not_shrink_with_a_slower_pull() -> None:
    """The frictionless loop's width is the damping's lag and falls with the pull's rate
    (4x slower: 0.043 -> 0.011 rad at 3 N on segment 1); friction adds a width that does
    not (μ = 0.3 less μ = 0: 0.047 and 0.046 rad on segment 1, 0.093 and 0.090 on
    segment 2, at 2 s and 8 s per half)."""
    fast = [loop.gap(3.0) for loop in run_hysteresis((0.0, 0.3), ramp=2.0)]
    slow = [loop.gap(3.0) for loop in run_hysteresis((0.0, 0.3), ramp=8.0)]
    assert np.all(slow[0] < 0.3 * fast[0])  # the viscous width falls ~1/ramp
    excess_fast, excess_slow = fast[1] - fast[0], slow[1] - slow[0]
    assert np.all(excess_slow > 0.03)
    np.testing.assert_allclose(excess_slow, excess_fast, rtol=0.1)
