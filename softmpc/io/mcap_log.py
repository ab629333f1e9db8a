"""Runs as MCAP files, and runs and measurements read back from MCAP files and ROS 2 bags.

:func:`save_mcap` writes a simulated run, :func:`log_to_mcap` the real-time runner's log,
both through :func:`write_mcap`: one MCAP file (the ``ros2`` profile, zstd-compressed
chunks, with its index and summary) of the topics of :mod:`softmpc.io.run_topics`, every
message CDR-encoded with its ROS 2 definition as the channel's ``ros2msg`` schema; the arm
as the attachment ``arm.toml`` (its arm file, :func:`~softmpc.io.arm_file.arm_to_toml`;
a robot adds ``robot.urdf``) and the run's settings as the metadata record ``softmpc``
(each value JSON). ``ros2 bag play``, Foxglove and any MCAP reader open it. The file is
written to a temporary name and renamed when complete.

Reading goes through rosbags' reader, which opens an MCAP file or a ROS 2 bag folder
(``metadata.yaml`` with sqlite3 or MCAP storage) and decodes each message by the
definition stored with it: :func:`read_recording` gives back a run written here,
:func:`read_result` the :class:`~softmpc.sim.result.SimulationResult` itself;
:func:`softmpc.io.ros_record.read_record` the measured record ``softmpc fit`` fits.

Why these libraries: ``mcap`` is the format's reference implementation (writer with
attachments, metadata and the summary index; reader of attachments and metadata);
``rosbags`` reads both bag storages and MCAP without ROS and holds the ROS 2 message
definitions (:mod:`softmpc.io.ros_messages`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from softmpc._atomic import staged_file
from softmpc.errors import DataError, MissingDependencyError
from softmpc.io import ros_messages as ros
from softmpc.io import run_topics as topics
from softmpc.io.run_topics import RunRecording, messages, topic_types
from softmpc.model.arm import SoftArm

try:
    from mcap.reader import make_reader
    from mcap.well_known import MessageEncoding, SchemaEncoding
    from mcap.writer import CompressionType, Writer
    from rosbags.highlevel import AnyReader
except ImportError as exc:
    raise MissingDependencyError(
        "MCAP files and ROS 2 bags need the mcap and rosbags packages: pip install 'softmpc[ros]'"
    ) from exc

__all__ = [
    "ARM_ATTACHMENT",
    "METADATA",
    "RecordingReader",
    "log_to_mcap",
    "read_arm",
    "read_recording",
    "read_result",
    "save_mcap",
    "write_mcap",
]

METADATA = "softmpc"
"""The name of the metadata record that holds a run's settings."""

ARM_ATTACHMENT = "arm.toml"
"""The attachment that holds the arm file of the arm the run was made with."""

_LIBRARY = "softmpc"


def write_mcap(
    recording: RunRecording,
    path: str | os.PathLike[str],
    model: Any,
    *,
    attachments: Mapping[str, tuple[str, bytes]] | None = None,
    force: bool = True,
) -> Path:
    """Write ``recording`` as an MCAP file (module docstring); returns the path.

    Args:
        recording: the run.
        path: the file to write.
        model: the arm (or robot) it ran on, which the scene draws.
        attachments: name -> (media type, content) to attach.
        force: replace an existing file; when false, an existing file is an error.

    Raises:
        OutputExistsError: the file exists and ``force`` is false.
        InvalidParameterError: the file cannot be written.
    """
    target = Path(path)
    kinds = topic_types(recording)
    with staged_file(target, force=force) as tmp, tmp.open("wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=_LIBRARY)
        schemas = {
            kind: writer.register_schema(
                name=kind, encoding=SchemaEncoding.ROS2, data=ros.definition(kind).encode()
            )
            for kind in dict.fromkeys(kinds.values())
        }
        channels = {
            topic: writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.CDR, schema_id=schemas[kind]
            )
            for topic, kind in kinds.items()
        }
        for topic, ns, message in messages(recording, model):
            writer.add_message(
                channels[topic],
                log_time=ns,
                publish_time=ns,
                data=ros.encode(message, kinds[topic]),
            )
        for name, (media_type, data) in (attachments or {}).items():
            writer.add_attachment(
                create_time=0, log_time=0, name=name, media_type=media_type, data=data
            )
        settings = {**recording.settings, "names": list(recording.names)}
        settings["n_rigid"] = recording.n_rigid
        if recording.tip is not None:
            settings["tip_size"] = recording.tip.shape[1]
        writer.add_metadata(METADATA, {key: json.dumps(v) for key, v in settings.items()})
        writer.finish()
    return target


def _model_attachments(model: Any) -> dict[str, tuple[str, bytes]]:
    from softmpc.io.arm_file import arm_to_toml

    arm = model if isinstance(model, SoftArm) else model.arms[0]
    files = {ARM_ATTACHMENT: ("application/toml", arm_to_toml(arm).encode())}
    if not isinstance(model, SoftArm) and hasattr(model, "urdf"):
        files["robot.urdf"] = ("application/xml", model.urdf().encode())
    return files


def save_mcap(
    result: Any,
    path: str | os.PathLike[str],
    model: Any,
    *,
    settings: Mapping[str, Any] | None = None,
    force: bool = True,
) -> Path:
    """Write a simulated run as an MCAP file, its arm attached; returns the path.

    Args:
        result: the :class:`~softmpc.sim.result.SimulationResult`.
        path: the file to write.
        model: the :class:`~softmpc.model.arm.SoftArm` (or robot) it ran on.
        settings: more settings for the ``softmpc`` metadata (scenario, controller, ...).
        force: replace an existing file.

    Raises:
        ShapeError: the result does not belong to ``model``.
        OutputExistsError, InvalidParameterError: as :func:`write_mcap`.
    """
    recording = topics.recording_from_result(result, model, settings)
    return write_mcap(recording, path, model, attachments=_model_attachments(model), force=force)


def log_to_mcap(
    log: str | os.PathLike[str],
    path: str | os.PathLike[str],
    arm: SoftArm,
    *,
    force: bool = True,
) -> Path:
    """Write the real-time runner's CSV log as an MCAP file, the arm attached.

    Raises:
        DataError: as :func:`~softmpc.io.run_topics.recording_from_log`.
        OutputExistsError, InvalidParameterError: as :func:`write_mcap`.
    """
    recording = topics.recording_from_log(log, arm)
    return write_mcap(recording, path, arm, attachments=_model_attachments(arm), force=force)


class RecordingReader:
    """An MCAP file or ROS 2 bag folder opened for reading (a context manager).

    Attributes:
        path: the file or folder.
        topics: topic -> message type, of every topic in it.

    Raises:
        DataError: the path does not exist, or is not a complete MCAP file or bag.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.name = self.path.name
        if not self.path.exists():
            raise DataError(f"{self.path}: no such file or bag folder")
        if self.path.is_dir() and not (self.path / "metadata.yaml").is_file():
            raise DataError(
                f"{self.path}: not a ROS 2 bag folder (it has no metadata.yaml); give the "
                "bag's folder or an .mcap file"
            )
        if self.path.is_file() and self.path.suffix.lower() != ".mcap":
            raise DataError(f"{self.path}: expected an .mcap file or a ROS 2 bag folder")
        self._reader: Any = None

    def __enter__(self) -> RecordingReader:
        with self._errors():
            self._reader = AnyReader([self.path], default_typestore=ros.typestore())
            self._reader.open()
        connections = self._reader.connections
        self.topics: dict[str, str] = {c.topic: c.msgtype for c in connections}
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    @contextmanager
    def _errors(self) -> Iterator[None]:
        """Any failure of the reader as a DataError naming the file."""
        try:
            yield
        except DataError:
            raise
        except Exception as exc:
            detail = " ".join(str(exc).split()) or type(exc).__name__
            raise DataError(
                f"{self.path}: cannot read it as an MCAP file or ROS 2 bag ({detail}); is it "
                "complete (a recording cut short has no summary at its end)?"
            ) from exc

    def messages(self, wanted: list[str]) -> Iterator[tuple[str, int, Any]]:
        """The messages of the topics ``wanted``, decoded, as (topic, log time [ns], message)."""
        reader = self._reader
        chosen = [c for c in reader.connections if c.topic in wanted]
        with self._errors():
            for connection, log_time, data in reader.messages(connections=chosen):
                yield connection.topic, int(log_time), reader.deserialize(data, connection.msgtype)

    def channels(self) -> dict[str, tuple[str, str]]:
        """Topic -> (message type, its ros2msg definition), of every topic.

        A bag that stores no definitions (older sqlite3 bags) gets the standard ones.
        """
        out: dict[str, tuple[str, str]] = {}
        with self._errors():
            for c in self._reader.connections:
                text = c.msgdef.data or ros.definition(c.msgtype)
                out.setdefault(c.topic, (c.msgtype, text))
        return out

    def raw(self) -> Iterator[tuple[str, int, bytes]]:
        """Every message undecoded, in time order: (topic, log time [ns], CDR bytes)."""
        with self._errors():
            for connection, log_time, data in self._reader.messages():
                yield connection.topic, int(log_time), bytes(data)

    def metadata(self) -> dict[str, Any]:
        """The ``softmpc`` metadata record of an MCAP file, values decoded ({} if none)."""
        for record in self._mcap_records("metadata"):
            if record.name == METADATA:
                with self._errors():
                    return {key: json.loads(value) for key, value in record.metadata.items()}
        return {}

    def attachment(self, name: str) -> bytes | None:
        """The content of attachment ``name`` of an MCAP file, or None."""
        for record in self._mcap_records("attachments"):
            if record.name == name:
                return bytes(record.data)
        return None

    def _mcap_records(self, kind: str) -> Iterator[Any]:
        files = [self.path] if self.path.is_file() else sorted(self.path.glob("*.mcap"))
        for file in files:
            with self._errors(), file.open("rb") as fh:
                reader = make_reader(fh)
                records = (
                    reader.iter_metadata() if kind == "metadata" else reader.iter_attachments()
                )
                yield from list(records)


def read_arm(path: str | os.PathLike[str]) -> SoftArm | None:
    """The arm attached to a recording (:data:`ARM_ATTACHMENT`), or None if it has none.

    Raises:
        DataError: the recording cannot be read; ConfigError: the attached arm file is bad.
    """
    from softmpc.io import arm_file

    with RecordingReader(path) as reader:
        data = reader.attachment(ARM_ATTACHMENT)
    if data is None:
        return None
    try:
        mapping = arm_file.tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, arm_file.tomllib.TOMLDecodeError) as exc:
        raise DataError(
            f"{Path(path).name}: its {ARM_ATTACHMENT} is not an arm file ({exc})"
        ) from exc
    return arm_file.arm_from_mapping(mapping)


def _stacked(values: list[np.ndarray], what: str, source: str) -> np.ndarray:
    """Rows of equal length as a (k, width) array, or a DataError naming the first odd one."""
    if not values:
        return np.empty((0, 0))
    width = values[0].shape[0]
    for k, row in enumerate(values):
        if row.shape[0] != width:
            raise DataError(
                f"{source}: {what}: message {k} has {row.shape[0]} values, the first had {width}"
            )
    return np.array(values, dtype=float).reshape(len(values), width)


def read_recording(path: str | os.PathLike[str]) -> RunRecording:
    """A run written by :func:`write_mcap`, read back (the arrays bit for bit; the times to
    the nanosecond of the stamps).

    Raises:
        DataError: the file cannot be read, or was not written by softmpc (no ``softmpc``
            metadata), or its topics disagree with each other.
    """
    with RecordingReader(path) as reader:
        settings = reader.metadata()
        if not settings:
            raise DataError(
                f"{reader.path}: no '{METADATA}' metadata: not a run written by softmpc "
                f"(its topics: {', '.join(sorted(reader.topics)) or 'none'})"
            )
        found: dict[str, list[tuple[int, Any]]] = {}
        for topic, log_time, message in reader.messages(list(reader.topics)):
            found.setdefault(topic, []).append((log_time, message))
    name = reader.name
    names = tuple(settings.pop("names"))
    n_rigid = int(settings.pop("n_rigid", 0))
    joints = found.get(topics.JOINT_STATES, [])
    if not joints:
        raise DataError(f"{name}: no messages on {topics.JOINT_STATES}")
    t = np.array([ros.seconds(ros.stamp_of(m)) for _, m in joints])
    count = t.shape[0]

    def joint_field(topic: str, attribute: str) -> np.ndarray | None:
        rows = [np.asarray(getattr(m, attribute), float) for _, m in found.get(topic, [])]
        if not rows or rows[0].shape[0] == 0:
            return None
        return _sized(_stacked(rows, f"{topic} {attribute}", name), topic, name, count)

    def arrays(topic: str) -> tuple[str, np.ndarray] | None:
        if topic not in found:
            return None
        decoded = [ros.multi_array_values(m) for _, m in found[topic]]
        values = np.array([v for _, v in decoded], dtype=float)
        return decoded[0][0][0], _sized(values, topic, name, count)

    def points(topic: str, width: int) -> np.ndarray | None:
        if topic not in found:
            return None
        rows = [[m.point.x, m.point.y, m.point.z][:width] for _, m in found[topic]]
        return _sized(np.array(rows, dtype=float), topic, name, count)

    command = arrays(topics.COMMAND)
    z = arrays(topics.ACTUATOR_STATE)
    contacts = arrays(topics.CONTACTS)
    tip_width = int(settings.pop("tip_size", 3))
    series = {
        topic: np.array([m.data for _, m in found[topic]], dtype=float)
        for topic in found
        if topic == topics.OBJECTIVE or topic.startswith((topics.TIMING, topics.LOG))
    }
    return RunRecording(
        t=t,
        names=names,
        q=joint_field(topics.JOINT_STATES, "position"),  # type: ignore[arg-type]
        dq=joint_field(topics.JOINT_STATES, "velocity"),
        tau=joint_field(topics.JOINT_STATES, "effort"),
        q_ref=joint_field(topics.REFERENCE, "position"),
        command=None if command is None else command[1],
        command_label="u" if command is None else command[0],
        z=None if z is None else z[1],
        tip=points(topics.TIP, tip_width),
        tip_ref=points(topics.TIP_REFERENCE, tip_width),
        tip_world=points(topics.TIP_WORLD, 3),
        q_est=joint_field(topics.ESTIMATE, "position"),
        dq_est=joint_field(topics.ESTIMATE, "velocity"),
        contact_point=None if contacts is None else contacts[1][:, :, :3].copy(),
        contact_force=None if contacts is None else contacts[1][:, :, 3:].copy(),
        series=series,
        n_rigid=n_rigid,
        settings=settings,
    )


def _sized(values: np.ndarray, topic: str, source: str, count: int) -> np.ndarray:
    if values.shape[0] != count:
        raise DataError(
            f"{source}: {topic} has {values.shape[0]} messages, {topics.JOINT_STATES} {count}"
        )
    return values


def read_result(path: str | os.PathLike[str]) -> Any:
    """A simulated run written by :func:`save_mcap`, as its
    :class:`~softmpc.sim.result.SimulationResult`.

    Raises:
        DataError: as :func:`read_recording`; a recording of a real-time run (no
            simulated run's settings).
    """
    from softmpc.sim.result import SimulationResult

    r = read_recording(path)
    s = r.settings
    if s.get("source") != "simulate":
        raise DataError(
            f"{Path(path).name}: a recording of a {s.get('source', 'foreign')} run, not of a "
            "simulated one: read it with read_recording"
        )
    if r.tau is None or r.dq is None or r.q_ref is None or r.tip is None or r.tip_ref is None:
        raise DataError(
            f"{Path(path).name}: the recording lacks some of τ, q̇, q_ref, the tips: a "
            "simulated run has them all"
        )
    objective = r.series.get(topics.OBJECTIVE)
    return SimulationResult(
        t=r.t,
        q=r.q,
        dq=r.dq,
        q_ref=r.q_ref,
        tau=r.tau,
        tip=r.tip,
        tip_ref=r.tip_ref,
        objective=objective,
        controller_time=r.series.get(topics.TIMING + "controller_time", np.empty(0)),
        control_dt=float(s["control_dt"]),
        physics_dt=None if s.get("physics_dt") is None else float(s["physics_dt"]),
        integrator=str(s.get("integrator", "dp5")),
        u=r.u,
        z=r.z,
        record_every=int(s.get("record_every", 1)),
        n_rigid=r.n_rigid,
        tip_world=r.tip_world,
    )
