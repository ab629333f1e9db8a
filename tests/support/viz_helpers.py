"""What the viewer's tests share: a result to draw and the check that no process is left.

(test_scene.py, test_trajectory.py, test_replay.py, test_live.py, test_viewer_browser.py.)
"""

from __future__ import annotations

import time

import numpy as np
import psutil
import pytest

import softmpc
from softmpc.model.arm import SoftArm
from softmpc.model.kinematics import tip_position
from softmpc.sim.result import SimulationResult

ARM = softmpc.PAPER_ARM


def make_result(
    arm: SoftArm = ARM, duration: float = 3.0, dt: float = 1e-3, *, rise: float = 1.0
) -> SimulationResult:
    """A result from a kinematic trajectory: a ramp reference, an arm lagging behind it.

    Every field is consistent with the trajectory, but it is built from arrays instead of a
    simulation: these tests are about drawing, not dynamics.
    """
    t = np.arange(round(duration / dt) + 1) * dt
    target = np.linspace(0.35, 0.45, arm.n_segments)
    q_ref = np.minimum(t / rise, 1.0)[:, None] * target
    q = q_ref * (1.0 - np.exp(-5.0 * t))[:, None]
    dq = np.gradient(q, t, axis=0)
    tip = np.array([tip_position(qk, arm) for qk in q])
    tip_ref = np.array([tip_position(qk, arm) for qk in q_ref])
    return SimulationResult(
        t=t,
        q=q,
        dq=dq,
        q_ref=q_ref,
        tau=np.zeros_like(q),
        tip=tip,
        tip_ref=tip_ref,
        objective=None,
        controller_time=np.zeros(t.shape[0] - 1),
        control_dt=dt,
        physics_dt=dt,
    )


def child_processes() -> set[int]:
    return {p.pid for p in psutil.Process().children(recursive=True)}


@pytest.fixture(autouse=True)
def no_leftover_processes():
    """Every test ends every process it started (checked after the test).

    A module's tests use it by importing it (it is autouse).
    """
    before = child_processes()
    yield
    deadline = time.monotonic() + 5.0
    while (left := child_processes() - before) and time.monotonic() < deadline:
        time.sleep(0.05)
    for pid in left:  # do not leak them into later tests, but fail this one
        try:
            psutil.Process(pid).kill()
        except psutil.NoSuchProcess:
            pass
    assert not left, f"processes left running after the test: {sorted(left)}"
