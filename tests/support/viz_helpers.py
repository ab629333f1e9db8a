"""What the viewer's tests share: a result to draw, a run among obstacles, and the check
that no process is left.

(test_scene.py, test_trajectory.py, test_replay.py, test_live.py, test_viewer_browser.py,
test_environment.py, test_video.py.)
"""

from __future__ import annotations

import dataclasses
import time
from types import SimpleNamespace

import numpy as np
import psutil
import pytest

import softmpc
from softmpc.model.arm import SoftArm
from softmpc.model.contact.shapes import Box, Cylinder, Plane, Sphere, rotation_about
from softmpc.model.kinematics import tip_position
from softmpc.sim.result import ContactRecord, SimulationResult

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


WALL_X = 0.0648  # [m] the wall scenario's plane for the paper's arm (0.45 L)
WALL_PAIR = 1  # the plane (obstacle 0) against the tip segment (segment 1)
BOX_PAIR = 6  # the box (obstacle 3) against the base segment (segment 0)
WALL_CONTACT = (1.01, 2.01)  # [s] when the wall pair touches
BOX_CONTACT = (0.5, 0.7)  # [s] when the box pair touches
BOX_FORCE = np.array([0.0, 0.3, 0.0])  # [N]
BOX_POINT = np.array([0.0, -0.02, 0.0])  # [m]
UNUSED_POINT = 9.0  # [m] where a pair is inactive its point means nothing: a far-off value


def contact_environment() -> tuple:
    """Four obstacles, one of each kind, the box turned about z."""
    return (
        Plane(point=(WALL_X, 0.0, 0.0), normal=(-1.0, 0.0, 0.0)),
        Sphere(center=(-0.05, 0.1, 0.0), radius=0.02),
        Cylinder(center=(-0.06, 0.03, 0.0), axis=(0.0, 0.6, 0.8), radius=0.01, length=0.05),
        Box(
            center=(0.0, -0.03, 0.0),
            half_extents=(0.03, 0.01, 0.02),
            rotation=rotation_about((0.0, 0.0, 1.0), 0.3),
        ),
    )


def wall_force(t: np.ndarray) -> np.ndarray:
    """The wall pair's force on the arm while it touches, (m, 3) [N]: from 0.5 N to past
    the arrows' clip (2.06 N at 2 s)."""
    t = np.asarray(t, dtype=float)
    return np.stack((-2.0 * (t - 1.0), np.full_like(t, 0.5), np.zeros_like(t)), axis=-1)


def wall_point(t: np.ndarray) -> np.ndarray:
    """The wall pair's contact point while it touches, (m, 3) [m]: sliding up the wall."""
    t = np.asarray(t, dtype=float)
    return np.stack((np.full_like(t, WALL_X), 0.12 + 0.01 * (t - 1.0), np.zeros_like(t)), -1)


def make_contact_result(duration: float = 3.0, dt: float = 1e-3) -> SimulationResult:
    """:func:`make_result` among :func:`contact_environment`'s obstacles, with a synthetic
    contact record (8 pairs): the wall pair touches over WALL_CONTACT with
    :func:`wall_force` at :func:`wall_point`, the box pair over BOX_CONTACT with a constant
    force; every other pair never touches."""
    result = make_result(duration=duration, dt=dt)
    t = result.t
    environment = contact_environment()
    k = 2 * len(environment)
    force = np.zeros((t.shape[0], k, 3))
    point = np.full((t.shape[0], k, 3), UNUSED_POINT)
    active = np.zeros((t.shape[0], k), dtype=bool)
    for pair, (start, end) in ((WALL_PAIR, WALL_CONTACT), (BOX_PAIR, BOX_CONTACT)):
        active[:, pair] = (t >= start - 1e-9) & (t <= end + 1e-9)
    on = active[:, WALL_PAIR]
    force[on, WALL_PAIR], point[on, WALL_PAIR] = wall_force(t[on]), wall_point(t[on])
    on = active[:, BOX_PAIR]
    force[on, BOX_PAIR], point[on, BOX_PAIR] = BOX_FORCE, BOX_POINT
    contacts = ContactRecord(
        force=force,
        point=point,
        active=active,
        gap=np.where(active, -1e-4, 0.01),
        obstacle=np.arange(k) // 2,
        segment=np.arange(k) % 2,
        environment=environment,
    )
    return dataclasses.replace(result, contacts=contacts)


OBJECT_START = np.array([0.09, 0.02, 0.0])  # [m] where the free box starts


def object_pose(t: np.ndarray) -> np.ndarray:
    """The free box's pose (x [m], y [m], θ [rad]) at t (m,), [s]: pushed along +x, turning."""
    t = np.asarray(t, dtype=float)
    return np.stack((OBJECT_START[0] + 0.01 * t, OBJECT_START[1] + 0.0 * t, 0.2 * t), axis=-1)


def make_object_result(duration: float = 1.0) -> SimpleNamespace:
    """:func:`make_contact_result` with a free box after the obstacles, moving by
    :func:`object_pose` (the record's ``objects``: (N+1, 1, 3); its shape, where it
    started, is the last item of ``environment``)."""
    result = make_contact_result(duration=duration)
    start = Box(center=tuple(OBJECT_START), half_extents=(0.01, 0.015, 0.01),
                rotation=rotation_about((0.0, 0.0, 1.0), 0.4))  # fmt: skip
    record = result.contacts
    contacts = SimpleNamespace(
        **{f.name: getattr(record, f.name) for f in dataclasses.fields(record)},
    )
    contacts.environment = (*record.environment, start)
    contacts.objects = object_pose(result.t)[:, None, :]
    return SimpleNamespace(t=result.t, q=result.q, q_ref=result.q_ref, contacts=contacts)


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
