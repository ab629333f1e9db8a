"""The NonlinearMPC study: the grasp's geometry, its metrics, and a short run of the study."""

from __future__ import annotations

import json
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from softmpc import PAPER_ARM
from softmpc.model.kinematics import tip_position
from softmpc.studies.nmpc import (
    GRASP_DISTANCE,
    GRASP_FIGURE,
    GRASP_OBSTACLE_RADIUS,
    NMPC_RUNS,
    TRACKING_FIGURE,
    grasp_clearance,
    grasp_limits,
    grasp_obstacle,
    grasp_reference,
    grasp_target,
    nmpc_document,
    nmpc_figures,
    nmpc_markdown,
    reach_time,
    run_nmpc_study,
)


def test_grasp_target_is_the_distance_away() -> None:
    straight = tip_position(np.zeros(2), PAPER_ARM)
    np.testing.assert_allclose(np.linalg.norm(grasp_target() - straight), GRASP_DISTANCE, rtol=1e-9)
    q_star = grasp_reference()(10.0)
    assert q_star[0] == q_star[1] > 0.0


def test_obstacle_blocks_the_straight_line_and_leaves_no_outer_route() -> None:
    obstacle = grasp_obstacle()
    q_star = grasp_reference()(10.0)
    path = np.array([tip_position(s * q_star, PAPER_ARM) for s in np.linspace(0.0, 1.0, 201)])
    distance = np.linalg.norm(path - obstacle.centre, axis=1)
    assert distance.min() < obstacle.radius  # the curvatures' straight line goes through it
    assert distance[0] > obstacle.radius  # the start is clear
    assert distance[-1] > obstacle.radius  # and so is the target
    # Beyond the circle, away from the base, lies only what the arm cannot reach.
    reach = PAPER_ARM.total_length
    assert np.linalg.norm(obstacle.centre) + obstacle.radius > reach
    assert obstacle.radius == GRASP_OBSTACLE_RADIUS


def test_grasp_limits_are_the_chambers_box() -> None:
    low, high = grasp_limits()
    np.testing.assert_allclose(low, [0.0, 0.0], atol=0)
    np.testing.assert_allclose(high, [1e-6 * 150e3] * 2, rtol=1e-12)  # g p_max


def test_reach_time_is_the_last_entry_into_the_tolerance() -> None:
    t = np.linspace(0.0, 1.0, 11)
    off = np.array([5, 4, 3, 0.5, 2, 0.5, 0.2, 0.1, 0.1, 0.1, 0.1]) * 1e-3
    result: Any = SimpleNamespace(t=t, tip=np.stack((off, np.zeros_like(off)), axis=1))
    assert reach_time(result, np.zeros(2), 1e-3) == pytest.approx(0.5)
    result.tip[-1, 0] = 2e-3
    assert reach_time(result, np.zeros(2), 1e-3) is None


def test_clearance_is_negative_inside_the_obstacle() -> None:
    obstacle = grasp_obstacle()
    q_star = grasp_reference()(10.0)
    q = np.array([np.zeros(2), 0.5 * q_star])  # straight, then on the straight line's middle
    study: Any = SimpleNamespace(arm=PAPER_ARM, grasp={"obstacle": obstacle})
    clearance = grasp_clearance(SimpleNamespace(t=np.arange(2.0), q=q), study)  # type: ignore[arg-type]
    straight = np.linalg.norm(tip_position(np.zeros(2), PAPER_ARM) - obstacle.centre)
    assert clearance[0] == pytest.approx(straight - obstacle.radius, abs=1e-4)
    assert clearance[1] < 0.0


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_short_study_reports_every_run() -> None:
    labels: list[str] = []
    study = run_nmpc_study(t_final=0.03, grasp_time=0.03, progress=labels.append)
    assert len(labels) == NMPC_RUNS
    assert set(study.runs) == {"ramp", "grasp", "lag"}
    doc = nmpc_document(study)
    json.dumps(doc, allow_nan=False)
    grasp = doc["scenarios"]["grasp"]
    assert set(grasp) == {"nonlinear-mpc", "mpc"}
    assert not grasp["nonlinear-mpc"]["reached_by_deadline"]  # 30 ms is too short
    markdown = nmpc_markdown(doc)
    assert "| grasp |" not in markdown  # the grasp has its own table
    assert markdown.count("| the paper's ramp |") == 2
    assert markdown.count("| the ramp, chambers lagging |") == 3
    assert set(nmpc_figures(study)) == {GRASP_FIGURE, TRACKING_FIGURE}
