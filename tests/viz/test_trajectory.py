"""A result's motion as the viewer plays it (softmpc.viz.trajectory.ReplayTrajectory)."""

from __future__ import annotations

import dataclasses
import math
import types

import numpy as np
import pytest
from viz_helpers import (
    ARM,
    contact_environment,
    make_contact_result,
    make_object_result,
    make_result,
    object_pose,
)

from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.model.actuators import IdealTorque, PressureLag, ValveChamber
from softmpc.model.arm import SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.references import constant
from softmpc.sim.loop import simulate
from softmpc.viz.trajectory import ReplayContacts, ReplayTrajectory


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


# --- pressures (a run through pressure chambers) -------------------------------------------


def with_actuator(actuator: object) -> SoftArm:
    return dataclasses.replace(ARM, actuator=actuator)


def test_an_ideal_torque_run_has_no_pressures() -> None:
    result = make_result(duration=0.1)
    for arm in (ARM, with_actuator(IdealTorque())):
        trajectory = ReplayTrajectory.from_result(result, arm)
        assert trajectory.pressure is None
        assert trajectory.load is None
        assert trajectory.load_at(np.array([0.0, 0.05])) is None
    # Chambers, but a result that carries neither z nor u (a kinematic one): none either.
    bare = types.SimpleNamespace(t=result.t, q=result.q)
    assert ReplayTrajectory.from_result(bare, with_actuator(PressureLag())).pressure is None


def test_lagged_chambers_show_their_state_over_p_max() -> None:
    result = make_result(duration=0.1)
    z = np.column_stack([np.linspace(0.0, 200e3, result.t.shape[0]), np.full(101, 30e3)])
    arm = with_actuator(PressureLag(p_max=(150e3, 100e3)))
    trajectory = ReplayTrajectory.from_result(dataclasses.replace(result, z=z), arm)
    np.testing.assert_array_equal(trajectory.pressure, z)
    np.testing.assert_array_equal(trajectory.full_scale, [150e3, 100e3])
    assert not trajectory.two_sided
    load = trajectory.load
    np.testing.assert_allclose(load[:, 1], 0.3, rtol=1e-12)
    np.testing.assert_allclose(load[:, 0], np.minimum(z[:, 0] / 150e3, 1.0), rtol=1e-12)
    times = np.array([0.0125, 0.05])
    np.testing.assert_allclose(
        trajectory.load_at(times)[:, 0], np.interp(times, result.t, load[:, 0]), rtol=1e-12
    )
    with pytest.raises(ShapeError, match=r"result.z must have shape \(101, 2\), got \(101, 3\)"):
        ReplayTrajectory.from_result(dataclasses.replace(result, z=np.zeros((101, 3))), arm)


def test_antagonistic_chambers_show_the_net_pressure_two_sided() -> None:
    result = make_result(duration=0.1)
    rng = np.random.default_rng(3)
    z = rng.uniform(0.0, 120e3, size=(101, 4))  # the chambers towards +q, then the others
    arm = with_actuator(PressureLag(p_min=0.0, p_max=120e3, antagonistic=True))
    trajectory = ReplayTrajectory.from_result(dataclasses.replace(result, z=z), arm)
    np.testing.assert_allclose(trajectory.pressure, z[:, :2] - z[:, 2:], rtol=1e-12)
    np.testing.assert_array_equal(trajectory.full_scale, [120e3, 120e3])
    assert trajectory.two_sided
    assert trajectory.load.min() < -0.5 < 0.5 < trajectory.load.max()


def test_a_valve_shows_its_chamber_over_the_supply_pressure() -> None:
    result = make_result(duration=0.1)
    z = np.full((101, 2), 50e3)
    arm = with_actuator(ValveChamber(supply_pressure=(250e3, 200e3)))
    trajectory = ReplayTrajectory.from_result(dataclasses.replace(result, z=z), arm)
    np.testing.assert_allclose(trajectory.load, np.tile([0.2, 0.25], (101, 1)), rtol=1e-12)


def test_an_ideal_pressure_source_shows_the_command_that_reached_it() -> None:
    # A simulated run: the torque the loop recorded is g · p of the pressure that reached
    # the chamber (delayed, clipped), an oracle independent of the viewer's reading of u.
    lag = PressureLag(gain=1e-6, p_min=0.0, p_max=150e3, tau_up=0.0, tau_down=0.0, delay=5e-3)
    plant = Plant(CurvatureDynamics(ARM), lag)

    class Steps:
        def reset(self) -> None:
            pass

        def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, ref: object) -> np.ndarray:
            return np.array([200e3 if t >= 0.02 else 40e3, -10e3 + 1e6 * t])  # clipped both ends

    result = simulate(plant, Steps(), constant([0.0, 0.0]), 0.1)
    assert result.z is None  # no state: the pressure is the command
    trajectory = ReplayTrajectory.from_result(result, ARM, lag)
    np.testing.assert_allclose(trajectory.pressure * 1e-6, result.tau, rtol=1e-12, atol=1e-15)
    # The delay shows: the step at 20 ms reaches the chamber at 25 ms (samples 24, 25).
    np.testing.assert_allclose(result.t[[24, 25]], [0.024, 0.025], rtol=1e-12)
    np.testing.assert_allclose(trajectory.pressure[[24, 25], 0], [40e3, 150e3])
    np.testing.assert_allclose(trajectory.pressure[:5, 1], 0.0)  # before the first arrives
    with pytest.raises(SoftMPCTypeError, match="actuator must implement the Actuator protocol"):
        ReplayTrajectory.from_result(result, ARM, "chambers")  # type: ignore[arg-type]


# --- the contacts of a run among obstacles ----------------------------------------------


def tiny_record(**changes: object) -> types.SimpleNamespace:
    """Four samples of one pair: touching at the middle two, a far-off point elsewhere."""
    record = types.SimpleNamespace(
        force=np.array([[[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], [[3.0, 2.0, 0.0]], [[0.0] * 3]]),
        point=np.array([[[9.0] * 3], [[0.1, 0.2, 0.0]], [[0.3, 0.0, 0.0]], [[9.0] * 3]]),
        active=np.array([[False], [True], [True], [False]]),
        environment=(contact_environment()[0],),
    )
    for name, value in changes.items():
        setattr(record, name, value)
    return record


def test_a_contact_run_carries_its_contacts_and_a_free_run_none() -> None:
    result = make_contact_result(duration=1.0)
    trajectory = ReplayTrajectory.from_result(result, ARM)
    assert trajectory.contacts is not None
    assert trajectory.contacts.environment == result.contacts.environment
    assert trajectory.contacts.n_pairs == 8
    np.testing.assert_array_equal(trajectory.contacts.active, result.contacts.active)
    assert ReplayTrajectory.from_result(make_result(duration=1.0), ARM).contacts is None
    assert (
        ReplayTrajectory.from_result(make_result(duration=1.0), ARM).contacts_at(np.array([0.5]))
        is None
    )


def test_contacts_resample_active_by_nearest_and_never_blend_a_meaningless_point() -> None:
    contacts = ReplayContacts.from_record(tiny_record(), 4)
    t = np.array([0.0, 1.0, 2.0, 3.0])
    force, point, active = contacts.at(t, np.array([0.4, 0.6, 1.25, 2.0, 2.4, 2.6, 3.0]))
    np.testing.assert_array_equal(active[:, 0], [False, True, True, True, True, False, False])
    # 0.6: nearest sample 1 touches, sample 0 does not: sample 1's force and point whole.
    np.testing.assert_allclose(force[1, 0], [1.0, 0.0, 0.0], atol=0.0)
    np.testing.assert_allclose(point[1, 0], [0.1, 0.2, 0.0], atol=0.0)
    # 1.25: both neighbours touch: linear interpolation, a quarter of the way.
    np.testing.assert_allclose(force[2, 0], [1.5, 0.5, 0.0], rtol=1e-12)
    np.testing.assert_allclose(point[2, 0], [0.15, 0.15, 0.0], rtol=1e-12)
    # 2.0 and 2.4: sample 2 (touching) is the nearest; sample 3's far-off point is not mixed in.
    np.testing.assert_allclose(point[3:5, 0], [[0.3, 0.0, 0.0]] * 2, atol=0.0)
    np.testing.assert_allclose(force[3:5, 0], [[3.0, 2.0, 0.0]] * 2, atol=0.0)
    np.testing.assert_allclose(force[5:, 0], 0.0, atol=0.0)  # inactive: the zero force


@pytest.mark.parametrize(
    ("changes", "error", "match"),
    [
        ({"active": np.zeros((3, 1), dtype=bool)}, ShapeError,
         r"contacts\.active must have shape \(N\+1, k\) with N\+1 = 4.*got \(3, 1\)"),
        ({"point": np.zeros((4, 2, 3))}, ShapeError,
         r"contacts\.point must have shape \(N\+1, k, 3\).*got \(4, 2, 3\)"),
        ({"force": np.zeros((4, 3))}, ShapeError,
         r"contacts\.force must have shape \(N\+1, k, 3\).*got \(4, 3\)"),
        ({"force": np.full((4, 1, 3), np.nan)}, InvalidParameterError, r"must be finite, got NaN"),
        ({"environment": (object(),)}, SoftMPCTypeError, r"environment\[0\] must be a Plane"),
        ({"environment": None}, SoftMPCTypeError, r"must be a sequence of obstacles, got NoneType"),
    ],
)  # fmt: skip
def test_a_bad_contact_record_is_refused(changes: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        ReplayContacts.from_record(tiny_record(**changes), 4)


def test_a_record_without_its_fields_is_refused() -> None:
    result = dataclasses.replace(make_result(duration=0.5), contacts=types.SimpleNamespace())
    with pytest.raises(SoftMPCTypeError, match=r"result\.contacts must have attribute 'force'"):
        ReplayTrajectory.from_result(result, ARM)


def test_a_free_objects_poses_resample_linearly() -> None:
    result = make_object_result(duration=1.0)
    trajectory = ReplayTrajectory.from_result(result, ARM)
    assert trajectory.contacts.n_moving == 1
    times = np.array([0.0, 0.2505, 1.0])
    np.testing.assert_allclose(
        trajectory.objects_at(times)[:, 0], object_pose(times), rtol=1e-12, atol=1e-15
    )
    assert (
        ReplayTrajectory.from_result(make_contact_result(duration=0.5), ARM).objects_at(times)
        is None
    )


def test_bad_free_object_poses_are_refused() -> None:
    record = tiny_record(objects=np.zeros((4, 2, 3)))  # two objects, one item
    with pytest.raises(
        ShapeError,
        match=r"contacts\.objects must have shape \(N\+1, m, 3\).*1 <= m <= 1.*got \(4, 2, 3\)",
    ):
        ReplayContacts.from_record(record, 4)
    record = tiny_record(objects=np.full((4, 1, 3), np.inf))
    with pytest.raises(InvalidParameterError, match=r"contacts\.objects must be finite"):
        ReplayContacts.from_record(record, 4)
