"""Runs as MCAP files (softmpc.io.mcap_log): the round trip, other readers, bags, bad input."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("mcap_ros2")
pytest.importorskip("rosbags")

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ros_bags import write_bag
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.typesys import Stores, get_typestore

import softmpc
from softmpc.errors import DataError, OutputExistsError, ShapeError
from softmpc.ident.data import load_records
from softmpc.ident.excite import excite
from softmpc.io import ros_messages as ros
from softmpc.io import run_topics as topics
from softmpc.io.mcap_log import (
    ARM_ATTACHMENT,
    log_to_mcap,
    read_arm,
    read_recording,
    read_result,
    save_mcap,
)
from softmpc.io.ros_record import read_record
from softmpc.model.actuators import PressureLag
from softmpc.model.plant import Plant
from softmpc.realtime.log import RunLog
from softmpc.sim.result import SimulationResult

ARM = softmpc.PAPER_ARM
FIELDS = ("q", "dq", "q_ref", "tau", "tip", "tip_ref", "objective", "controller_time")


@pytest.fixture(scope="module")
def ramp() -> SimulationResult:
    dyn = softmpc.CurvatureDynamics(ARM)
    return softmpc.simulate(dyn, softmpc.AnalyticMPC(dyn, dt=1e-3), softmpc.paper_ramp, 0.25)


@pytest.fixture(scope="module")
def ramp_file(ramp: SimulationResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mcap") / "ramp.mcap"
    save_mcap(ramp, path, ARM, settings={"scenario": "ramp", "controller": "mpc"})
    return path


def _assert_times(actual: np.ndarray, desired: np.ndarray) -> None:
    """Times come back as the float nearest their nanosecond stamp: within 1 ulp."""
    np.testing.assert_allclose(actual, desired, rtol=0, atol=np.spacing(np.max(desired)))


def test_a_run_round_trips_to_the_float(ramp: SimulationResult, ramp_file: Path) -> None:
    back = read_result(ramp_file)
    _assert_times(back.t, ramp.t)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(ramp, name), err_msg=name)
    assert back.u is None
    assert back.z is None
    assert (back.control_dt, back.physics_dt) == (ramp.control_dt, ramp.physics_dt)
    assert (back.integrator, back.record_every, back.n_rigid) == ("exprb43", 1, 0)
    recording = read_recording(ramp_file)
    assert recording.names == ("segment1", "segment2")
    assert recording.settings["scenario"] == "ramp"
    assert recording.settings["source"] == "simulate"
    assert read_arm(ramp_file) == ARM


def test_an_actuated_run_keeps_its_commands_and_pressures(tmp_path: Path) -> None:
    plant = Plant(softmpc.CurvatureDynamics(ARM), PressureLag(tau_up=0.02, tau_down=0.04))
    controller = softmpc.ActuatorMPC(plant, dt=1e-3)
    result = softmpc.simulate(plant, controller, softmpc.paper_ramp, 0.05)
    assert result.u is not None
    assert result.z is not None
    save_mcap(result, tmp_path / "lag.mcap", ARM)
    back = read_result(tmp_path / "lag.mcap")
    np.testing.assert_array_equal(back.u, result.u)
    np.testing.assert_array_equal(back.z, result.z)
    np.testing.assert_array_equal(back.tau, result.tau)
    labels = {m.layout.dim[0].label for _, _, m in _decoded(tmp_path / "lag.mcap", topics.COMMAND)}
    assert labels == {"u"}


def _decoded(path: Path, topic: str) -> list[tuple[int, str, object]]:
    """(log time, schema name, message) of ``topic`` by mcap's own reader and ROS 2 decoder."""
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [
            (message.log_time, schema.name, decoded)
            for schema, _, message, decoded in reader.iter_decoded_messages(topics=[topic])
        ]


def test_mcaps_own_reader_decodes_every_channel(ramp: SimulationResult, ramp_file: Path) -> None:
    with ramp_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        assert reader.get_header().profile == "ros2"
        kinds = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {}
        for _, channel, _, message in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert message is not None
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    n = ramp.t.shape[0]
    assert kinds[topics.JOINT_STATES] == "sensor_msgs/msg/JointState"
    assert kinds[topics.TIP] == "geometry_msgs/msg/PointStamped"
    assert kinds[topics.SCENE] == "visualization_msgs/msg/MarkerArray"
    assert counts[topics.JOINT_STATES] == counts[topics.REFERENCE] == counts[topics.TIP] == n
    assert counts[topics.TIMING + "controller_time"] == n - 1
    # 30 scene updates a second of the 0.25 s run, and the last sample
    assert counts[topics.SCENE] == 9
    assert softmpc.io.arm_file.arm_to_toml(ARM).encode() == attachments[ARM_ATTACHMENT]
    assert json.loads(metadata["softmpc"]["control_dt"]) == 1e-3
    (stamp, _, joint), *_ = _decoded(ramp_file, topics.JOINT_STATES)[5:6]
    assert list(joint.name) == ["segment1", "segment2"]  # type: ignore[attr-defined]
    np.testing.assert_array_equal(joint.position, ramp.q[5])  # type: ignore[attr-defined]
    np.testing.assert_array_equal(joint.effort, ramp.tau[5])  # type: ignore[attr-defined]
    assert stamp == 5_000_000


def test_rosbags_decodes_it_by_the_standard_definitions(ramp_file: Path) -> None:
    """Each channel's schema is the ROS 2 definition, and both Humble's and Jazzy's
    standard types decode the messages."""
    stores = [get_typestore(Stores.ROS2_HUMBLE), get_typestore(Stores.ROS2_JAZZY)]
    seen = set()
    with AnyReader([ramp_file]) as reader:
        for connection in reader.connections:
            assert connection.msgdef.data == ros.definition(connection.msgtype)
        for connection, _, data in reader.messages():
            for store in stores:
                message = store.deserialize_cdr(data, connection.msgtype)
            seen.add(connection.msgtype)
            if connection.topic == topics.SCENE:
                kinds = {m.ns: m.type for m in message.markers}
                assert kinds == {"arm": 4, "boundaries": 7, "reference": 4}
    assert seen == {
        "sensor_msgs/msg/JointState",
        "std_msgs/msg/Float64MultiArray",
        "geometry_msgs/msg/PointStamped",
        "std_msgs/msg/Float64",
        "visualization_msgs/msg/MarkerArray",
    }


def test_the_scene_draws_the_arm_at_its_pose(ramp: SimulationResult, ramp_file: Path) -> None:
    last = _decoded(ramp_file, topics.SCENE)[-1][2]
    arms = [m for m in last.markers if m.ns == "arm"]  # type: ignore[attr-defined]
    tip = arms[-1].points[-1]
    np.testing.assert_allclose([tip.x, tip.y, tip.z], [*ramp.tip[-1], 0.0], atol=1e-12)
    base = arms[0].points[0]
    assert (base.x, base.y, base.z) == (0.0, 0.0, 0.0)
    assert arms[0].header.frame_id == "world"
    np.testing.assert_allclose(arms[0].scale.x, 2 * ARM.segments[0].radius)


def test_a_robot_run_names_its_joints_and_draws_the_robot(tmp_path: Path) -> None:
    from softmpc.model.hybrid import HybridRobot
    from softmpc.studies.hybrid import run_robot

    robot = HybridRobot("double_pendulum", "link2", ARM)
    result = run_robot(robot, "pid", softmpc.paper_ramp, t_final=0.03)
    save_mcap(result, tmp_path / "robot.mcap", robot)
    back = read_result(tmp_path / "robot.mcap")
    for name in (*FIELDS, "tip_world"):
        np.testing.assert_array_equal(getattr(back, name), getattr(result, name), err_msg=name)
    assert back.n_rigid == 2
    names = read_recording(tmp_path / "robot.mcap").names
    assert names == tuple(robot.coordinate_names)
    scene = _decoded(tmp_path / "robot.mcap", topics.SCENE)[-1][2]
    placed = {m.ns: m for m in scene.markers}  # type: ignore[attr-defined]
    arms = [m for m in scene.markers if m.ns == "arm"]  # type: ignore[attr-defined]
    tip = arms[-1].points[-1]
    np.testing.assert_allclose([tip.x, tip.y, tip.z], result.tip_world[-1], atol=1e-9)
    assert len(placed["robot"].points) == 2
    with tmp_path.joinpath("robot.mcap").open("rb") as fh:
        names_attached = [a.name for a in make_reader(fh).iter_attachments()]
    assert names_attached == [ARM_ATTACHMENT, "robot.urdf"]


def test_contact_forces_are_written_as_a_table_and_drawn(
    ramp: SimulationResult, tmp_path: Path, rng: np.random.Generator
) -> None:
    n = ramp.t.shape[0]
    contacts = SimpleNamespace(point=rng.normal(size=(n, 2, 3)), force=rng.normal(size=(n, 2, 3)))
    result = SimpleNamespace(**{**vars(ramp), "contacts": contacts})
    save_mcap(result, tmp_path / "contact.mcap", ARM)
    back = read_recording(tmp_path / "contact.mcap")
    np.testing.assert_array_equal(back.contact_point, contacts.point)
    np.testing.assert_array_equal(back.contact_force, contacts.force)
    scene = _decoded(tmp_path / "contact.mcap", topics.SCENE)[0][2]
    arrows = [m for m in scene.markers if m.ns == "contacts"]  # type: ignore[attr-defined]
    assert [m.type for m in arrows] == [ros.ARROW, ros.ARROW]
    head = arrows[1].points[1]
    np.testing.assert_allclose(
        [head.x, head.y, head.z], contacts.point[0, 1] + 0.05 * contacts.force[0, 1]
    )


def test_coordinates_are_named_by_segment_for_every_kind_of_segment() -> None:
    assert topics.coordinate_names(ARM) == ["segment1", "segment2"]
    spatial = SimpleNamespace(
        segments=[
            SimpleNamespace(spatial=True, elongation=False),
            SimpleNamespace(spatial=True, elongation=True),
        ]
    )
    assert topics.coordinate_names(spatial) == [
        "segment1_bx",
        "segment1_by",
        "segment2_bx",
        "segment2_by",
        "segment2_e",
    ]
    robot = SimpleNamespace(coordinate_names=["joint1", "arm0_q1"])
    assert topics.coordinate_names(robot) == ["joint1", "arm0_q1"]


def test_a_result_of_another_model_is_refused(ramp: SimulationResult, tmp_path: Path) -> None:
    three = softmpc.SoftArm(segments=(*ARM.segments, ARM.segments[0]))
    with pytest.raises(ShapeError, match=r"result has 2 coordinates, the model 3 \(segment1"):
        save_mcap(ramp, tmp_path / "x.mcap", three)
    assert list(tmp_path.iterdir()) == []


def test_an_existing_file_is_kept_without_force(ramp: SimulationResult, tmp_path: Path) -> None:
    target = tmp_path / "run.mcap"
    target.write_bytes(b"keep")
    with pytest.raises(OutputExistsError, match="exists already"):
        save_mcap(ramp, target, ARM, force=False)
    assert target.read_bytes() == b"keep"


def test_a_failure_while_writing_leaves_no_file(
    ramp: SimulationResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*args: object, **kwargs: object) -> object:
        yield topics.JOINT_STATES, 0, ros.joint_state(0, ["segment1", "segment2"], [0.0, 0.0])
        raise RuntimeError("interrupted")

    monkeypatch.setattr("softmpc.io.mcap_log.messages", broken)
    with pytest.raises(RuntimeError, match="interrupted"):
        save_mcap(ramp, tmp_path / "run.mcap", ARM)
    assert list(tmp_path.iterdir()) == []


# ---- the real-time log ------------------------------------------------------------------


def _write_log(path: Path, rows: int = 40) -> np.ndarray:
    """A RunLog as the runner writes it (measured q̇, torque commands), its rows returned."""
    log = RunLog(
        path, n=2, n_u=2, torque_input=True, measured_dq=True, metadata={"rate_hz": 1000.0}
    )
    rng = np.random.default_rng(3)
    table = []
    for k in range(rows):
        t = 0.0123 + k * 1e-3 + rng.uniform(-2e-6, 2e-6)
        q, dq, ref = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        est = rng.normal(size=4)
        timing = [k * 1e-3, 1e-3 * (k + 1), 1.5e-4, 2e-5, 0.0]
        command = rng.normal(size=2) * 0.01
        log.sample([t, *q, *dq, *ref, *est, *timing], command)
        table.append([t, *q, *dq, *ref, *command, *est, *timing])
        if k == 5:
            log.event("a late sample")
    log.finish({"periods": rows}, None)
    return np.array(table)


def test_a_real_time_log_becomes_the_same_fit_record(tmp_path: Path) -> None:
    table = _write_log(tmp_path / "run.csv")
    log_to_mcap(tmp_path / "run.csv", tmp_path / "run.mcap", ARM)
    (from_csv,) = load_records(tmp_path / "run.csv", ARM)
    (from_mcap,) = load_records(tmp_path / "run.mcap", ARM)
    np.testing.assert_allclose(from_mcap.t, from_csv.t, rtol=0, atol=0.5e-9)  # ns stamps
    for name in ("q", "u", "dq"):
        np.testing.assert_array_equal(getattr(from_mcap, name), getattr(from_csv, name))
    recording = read_recording(tmp_path / "run.mcap")
    np.testing.assert_array_equal(recording.q_est, table[:, 9:11])
    np.testing.assert_array_equal(recording.series[topics.TIMING + "latency"], table[:, 15])
    assert recording.settings["rate_hz"] == 1000.0
    assert recording.settings["events"] == ["a late sample"]
    assert recording.settings["summary"] == {"periods": 40}
    np.testing.assert_allclose(recording.tip[3], softmpc.tip_position(table[3, 1:3], ARM))
    with pytest.raises(DataError, match="a recording of a control run, not of a simulated"):
        read_result(tmp_path / "run.mcap")


def test_a_log_without_the_arms_columns_is_refused(tmp_path: Path) -> None:
    _write_log(tmp_path / "run.csv")
    three = softmpc.SoftArm(segments=(*ARM.segments, ARM.segments[0]))
    with pytest.raises(DataError, match=r"no columns q1..q3 for the arm's 3 coordinates"):
        log_to_mcap(tmp_path / "run.csv", tmp_path / "run.mcap", three)
    assert not (tmp_path / "run.mcap").exists()


# ---- ROS 2 bags written by rosbags, and bad recordings -----------------------------------


@pytest.fixture(scope="module")
def measured(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    """Excited data of a stiffer, lighter arm as a CSV file, and its record."""
    folder = tmp_path_factory.mktemp("bag")
    truth = ARM.scaled(stiffness=1.25, damping=0.8)
    result = excite(truth, "steps", t_final=1.0, seed=4)
    result.save_csv(folder / "steps.csv")
    (record,) = load_records(folder / "steps.csv", ARM)
    return folder / "steps.csv", record


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP], ids=str)
def test_a_bag_recorded_on_a_bench_fits_as_its_csv(
    measured: tuple[Path, object], tmp_path: Path, storage: StoragePlugin
) -> None:
    csv_path, record = measured
    write_bag(tmp_path / "bag", record, storage=storage)
    (from_bag,) = [
        read_record(
            tmp_path / "bag",
            ARM,
            joint_topic="/finger/joint_states",
            input_topic="/finger/effort_commands",
        )
    ]
    np.testing.assert_array_equal(from_bag.q, record.q)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(from_bag.u, record.u)  # type: ignore[attr-defined]
    names = ("stiffness:shared", "damping:shared")
    from_csv = softmpc.fit(csv_path, ARM, names, max_evaluations=20)
    fitted = softmpc.fit([from_bag], ARM, names, max_evaluations=20)
    values, expected = (np.array(list(r.values.values())) for r in (fitted, from_csv))
    np.testing.assert_allclose(values, expected, rtol=1e-9)
    np.testing.assert_allclose(values, [1.25, 0.8], rtol=0.05)


def test_the_bag_readers_rules(measured: tuple[Path, object], tmp_path: Path) -> None:
    _, record = measured
    write_bag(tmp_path / "two", record, joint_topics=("/a/joint_states", "/b/joint_states"))
    with pytest.raises(DataError, match=r"2 sensor_msgs/msg/JointState topics \(/a/joint_state"):
        read_record(tmp_path / "two", ARM, input_topic="/finger/effort_commands")
    with pytest.raises(DataError, match=r"no input topic /softmpc/command \(topics: /a/joint"):
        read_record(tmp_path / "two", ARM, joint_topic="/a/joint_states")
    with pytest.raises(DataError, match="no joint topic /c/joint_states"):
        read_record(tmp_path / "two", ARM, joint_topic="/c/joint_states")
    with pytest.raises(DataError, match=r"input topic /a/joint_states has no effort values"):
        read_record(tmp_path / "two", ARM, joint_topic="/a/joint_states",
                    input_topic="/a/joint_states")  # fmt: skip
    three = softmpc.SoftArm(segments=(*ARM.segments, ARM.segments[0]))
    with pytest.raises(DataError, match=r"has 2 joints \(bend_a, bend_b\), the arm has 3 coor"):
        read_record(tmp_path / "two", three, joint_topic="/a/joint_states",
                    input_topic="/finger/effort_commands")  # fmt: skip
    with pytest.raises(DataError, match="no such file or bag folder"):
        read_record(tmp_path / "none", ARM)
    tmp_path.joinpath("empty").mkdir()
    with pytest.raises(DataError, match="not a ROS 2 bag folder"):
        load_records(tmp_path / "empty", ARM)


def test_joints_are_picked_by_name_among_others(
    measured: tuple[Path, object], tmp_path: Path
) -> None:
    _, record = measured
    part = SimpleNamespace(
        t=record.t,  # type: ignore[attr-defined]
        q=np.column_stack([record.q[:, 1], np.ones_like(record.t), record.q[:, 0]]),  # type: ignore[attr-defined]
        u=record.u,  # type: ignore[attr-defined]
        dq=np.zeros((record.t.shape[0], 3)),  # type: ignore[attr-defined]
    )
    write_bag(tmp_path / "bag", part, names=("segment2", "gripper", "segment1"),
              joint_topics=("/joint_states",), input_topic="/softmpc/command")  # fmt: skip
    (got,) = load_records(tmp_path / "bag", ARM)
    np.testing.assert_array_equal(got.q, record.q)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(got.dq, np.zeros_like(record.q))  # type: ignore[attr-defined]


def test_stamps_that_go_back_are_refused_by_the_fit_rules(
    measured: tuple[Path, object], tmp_path: Path
) -> None:
    _, record = measured
    t = record.t.copy()  # type: ignore[attr-defined]
    t[10], t[11] = t[11], t[10]
    swapped = SimpleNamespace(t=t, q=record.q, u=record.u, dq=record.dq)  # type: ignore[attr-defined]
    write_bag(tmp_path / "bag", swapped, joint_topics=("/joint_states",),
              input_topic="/softmpc/command", origin_ns=0)  # fmt: skip
    with pytest.raises(DataError, match=r"bag: time must be strictly increasing, got t = 0.011"):
        load_records(tmp_path / "bag", ARM)


def test_a_truncated_file_is_refused_in_one_line(ramp_file: Path, tmp_path: Path) -> None:
    data = ramp_file.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match=r"cut.mcap: cannot read it as an MCAP file .* complete"):
        load_records(cut, ARM)
    with pytest.raises(DataError, match="cannot read it as an MCAP file"):
        read_result(cut)
    tmp_path.joinpath("text.mcap").write_text("not mcap")
    with pytest.raises(DataError, match=r"text\.mcap: cannot read it"):
        read_arm(tmp_path / "text.mcap")


def test_a_file_softmpc_did_not_write_is_no_run(
    measured: tuple[Path, object], tmp_path: Path
) -> None:
    _, record = measured
    write_bag(tmp_path / "bag", record, storage=StoragePlugin.MCAP)
    (file,) = tmp_path.joinpath("bag").glob("*.mcap")
    with pytest.raises(DataError, match="no 'softmpc' metadata: not a run written by softmpc"):
        read_recording(file)
    assert read_arm(file) is None
