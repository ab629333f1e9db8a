"""The extended comparison (softmpc.studies.extended): cases, controllers, document, figure."""

from __future__ import annotations

import json

import numpy as np
import pytest

import softmpc
from softmpc.analysis.plots import save_figure
from softmpc.controllers import CONTROLLERS, Saturated
from softmpc.errors import InvalidParameterError
from softmpc.studies.extended import (
    CASES,
    COMPARISON_CONTROLLERS,
    TAU_LIMIT,
    Comparison,
    build_controller,
    case_limit,
    comparison_document,
    comparison_figure,
    comparison_markdown,
    run_comparison,
)


@pytest.fixture(scope="module")
def short() -> Comparison:
    """Every controller, every case, over the first 20 ms of the ramp (the 0.1 rad step)."""
    return run_comparison(t_final=0.02, physics_dt=2.5e-4)


def test_every_case_and_controller_runs(short):
    assert list(short.runs) == list(CASES)
    for runs in short.runs.values():
        assert list(runs) == list(COMPARISON_CONTROLLERS)
    limited = short.runs["limited"]
    for name, res in limited.items():
        assert np.max(np.abs(res.tau)) <= TAU_LIMIT, name
    # ConstrainedMPC keeps its limits in the unlimited cases; AnalyticMPC does not.
    assert np.max(np.abs(short.runs["mismatch"]["constrained-mpc"].tau)) <= TAU_LIMIT
    assert np.max(np.abs(short.runs["mismatch"]["mpc"].tau)) > 1.0
    # The mismatch case simulates the heavier plant: same controller, different motion.
    assert not np.allclose(short.runs["mismatch"]["pid"].q, short.runs["tip_force"]["pid"].q)


def test_document_table_and_figure(short, tmp_path):
    doc = comparison_document(short)
    json.dumps(doc)  # JSON-ready
    summary = doc["cases"]["limited"]["constrained-mpc"]
    res = short.runs["limited"]["constrained-mpc"]
    tip = np.abs(res.tip[-1] - res.tip_ref[-1]) * 1e3
    np.testing.assert_allclose(summary["tip_error_final_mm"], tip, rtol=1e-12)
    assert summary["tip_error_final_norm_mm"] == pytest.approx(np.hypot(*tip), rel=1e-12)
    assert summary["limit_exceeded"] is False
    assert "limit_exceeded" not in doc["cases"]["mismatch"]["mpc"]
    text = comparison_markdown(doc)
    for case in CASES.values():
        assert case.description in text
    for name in COMPARISON_CONTROLLERS:  # shown by class name: three MPCs compete
        assert text.count(f"| {CONTROLLERS[name].class_name} |") == len(CASES)
    assert text.count("| AnalyticMPC |") == len(CASES)
    # The settings recorded are the registry's defaults (the paper's for the MPCs and PID).
    settings = doc["settings"]["controllers"]
    assert settings["mpc"]["psi_q"] == (800.0, 100.0)
    assert settings["pid"]["kp"] == 4.0
    assert settings["integral-mpc"]["ki"] == 10.0
    assert settings["computed-torque"] == {
        "label": "ComputedTorque",
        "limits": "saturated, anti-windup",
        "kp": 1.0e4,
        "kd": 200.0,
        "ki": 0.0,
    }
    fig = comparison_figure(short)
    assert len(fig.axes) == 2 * len(CASES)
    save_figure(fig, tmp_path / "extended.png")
    assert (tmp_path / "extended.png").stat().st_size > 10_000
    zoom = comparison_figure(short, cases=["limited"], t_max=0.01)
    assert len(zoom.axes) == 2
    assert zoom.axes[0].get_xlim() == (0.0, 0.01)
    with pytest.raises(InvalidParameterError, match=r"cases must be a non-empty list of"):
        comparison_figure(short, cases=["nope"])


def test_controllers_are_the_registry_s_with_the_case_limits():
    """Every comparison controller is registered; limits follow the case, except that a
    controller that needs limits (ConstrainedMPC) keeps ±TAU_LIMIT everywhere."""
    assert set(COMPARISON_CONTROLLERS) <= set(CONTROLLERS)
    for name in COMPARISON_CONTROLLERS:
        assert case_limit(name, CASES["limited"]) == TAU_LIMIT
        expected = TAU_LIMIT if name == "constrained-mpc" else None
        assert case_limit(name, CASES["mismatch"]) == expected, name
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    clipped = build_controller("mpc", dyn, 1e-3, CASES["limited"])
    assert isinstance(clipped, Saturated)
    np.testing.assert_array_equal(clipped.tau_max, [TAU_LIMIT, TAU_LIMIT])
    assert isinstance(build_controller("mpc", dyn, 1e-3, CASES["tip_force"]), softmpc.AnalyticMPC)


def test_needs_a_case_and_a_controller():
    with pytest.raises(InvalidParameterError, match="at least one case and one controller"):
        run_comparison(t_final=0.01, cases={})
    with pytest.raises(InvalidParameterError, match=r"got 'pdi'; did you mean 'pid'\?"):
        run_comparison(t_final=0.01, controllers=["pdi"])


def test_a_subset_of_controllers(tmp_path):
    comp = run_comparison(t_final=0.01, physics_dt=2.5e-4, controllers=["pid"])
    assert [list(runs) for runs in comp.runs.values()] == [["pid"]] * len(CASES)
    assert comparison_document(comp)["settings"]["controllers"] == {
        "pid": {"label": "PID", "limits": "saturated, anti-windup", "kp": 4.0, "ki": 1.0, "kd": 0.0}
    }
