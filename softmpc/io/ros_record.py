"""Measured records for ``softmpc fit`` (and motions to view) from an MCAP file or a ROS 2
bag folder.

:func:`read_record` takes the coordinates from a ``sensor_msgs/JointState`` topic and the
input from a second topic, and gives the same in-memory
:class:`~softmpc.ident.data.Record` as a CSV file, which :mod:`softmpc.ident.data` then
checks and splits by its own rules (time strictly increasing, finite samples, uniform
sampling with gaps). What is ROS-specific is decided here:

- **The joint topic**: the one named, else ``/joint_states``, else the only JointState
  topic of the recording (several without a choice are refused). Its header stamps are
  the sample times t [s], counted from the whole second of the first one (so that stamps
  of an epoch clock keep their nanoseconds as floats; softmpc's own recordings start at
  0 and keep their times); ``position`` is q [rad], ``velocity`` q̇ [rad/s] when every
  message has one per joint.
- **The joints**: the arm's coordinates (:func:`~softmpc.io.run_topics.coordinate_names`)
  picked by name when the message names them all (other joints are ignored), else taken
  in the message's order when it has exactly as many; any other count is refused.
- **The input topic**: the one named, else ``/softmpc/command``; a
  ``std_msgs/Float64MultiArray`` (its data; its time is the message's log time) or a
  ``sensor_msgs/JointState`` (its ``effort``, at its header stamp, in the joints' order).
  The input held from a sample is the last input message at or before half a period
  after it: a command that a controller sends in answer to the sample acts over most of
  the period that follows (the samples before the first input are dropped; a delay beyond
  that is the fit's ``delay`` parameter).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from softmpc.errors import DataError
from softmpc.ident.data import Record
from softmpc.io import ros_messages as ros
from softmpc.io import run_topics as topics
from softmpc.io.mcap_log import RecordingReader, read_recording
from softmpc.io.run_topics import RunRecording
from softmpc.model.arm import SoftArm

__all__ = ["INPUT_TYPES", "read_motion", "read_record"]

INPUT_TYPES = (ros.MULTI_ARRAY, ros.JOINT_STATE)
"""The message types an input topic may have."""


def read_record(
    path: str | os.PathLike[str],
    arm: SoftArm,
    *,
    joint_topic: str | None = None,
    input_topic: str | None = None,
) -> Record:
    """The record of an MCAP file or ROS 2 bag folder for ``arm`` (module docstring).

    Args:
        path: the ``.mcap`` file or the bag's folder.
        arm: the arm the data were measured on (names and counts its coordinates).
        joint_topic: the JointState topic (None: ``/joint_states`` or the only one).
        input_topic: the input topic (None: ``/softmpc/command``).

    Raises:
        DataError: an unreadable or truncated file, a missing topic or one of another
            type, several JointState topics without a choice, a wrong joint count, input
            messages of unequal size or with stamps that go back, no sample after the
            first input.
    """
    expected = topics.coordinate_names(arm)
    with RecordingReader(path) as reader:
        source = reader.name
        joints = _joint_topic(reader, joint_topic)
        inputs = _input_topic(reader, input_topic)
        by_joint = inputs == joints or reader.topics[inputs] == ros.JOINT_STATE
        stamps: list[int] = []
        q: list[np.ndarray] = []
        dq: list[np.ndarray | None] = []
        input_times: list[int] = []
        u: list[np.ndarray] = []
        for topic, log_time, message in reader.messages([joints, inputs]):
            if topic == joints:
                index = _joints(message, expected, topic, source)
                stamps.append(ros.stamp_of(message))
                q.append(np.asarray(message.position, float)[index])
                velocity = np.asarray(message.velocity, float)
                same = velocity.shape[0] == len(message.position)
                dq.append(velocity[index] if same else None)
            if topic == inputs:
                if by_joint:
                    effort = np.asarray(message.effort, float)
                    if effort.shape[0] == 0:
                        raise DataError(f"{source}: input topic {topic} has no effort values")
                    input_times.append(ros.stamp_of(message))
                    u.append(effort[_joints(message, expected, topic, source, effort.shape[0])])
                else:
                    input_times.append(log_time)
                    u.append(ros.multi_array_values(message)[1].reshape(-1))
    if not stamps:
        raise DataError(f"{source}: no messages on {joints}")
    if not u:
        raise DataError(f"{source}: no messages on the input topic {inputs}")
    stamp_array = np.array(stamps)
    period = int(np.median(np.diff(stamp_array))) if len(stamps) > 1 else 0
    held = _held(stamp_array + period // 2, np.array(input_times), inputs, source)
    keep = held >= 0
    if not keep.any():
        raise DataError(
            f"{source}: no {joints} sample within half a period before the first input "
            f"message on {inputs} or after it (that input at "
            f"{ros.seconds(input_times[0]):.6g} s, the last sample at "
            f"{ros.seconds(stamps[-1]):.6g} s)"
        )
    rows = np.flatnonzero(keep)
    widths = {row.shape[0] for row in u}
    if len(widths) > 1:
        raise DataError(f"{source}: the messages on {inputs} have {sorted(widths)} values")
    velocities = [dq[k] for k in rows]
    t = _times(stamps)
    return Record(
        t=t[rows],
        q=np.array([q[k] for k in rows]),
        u=np.array([u[held[k]] for k in rows]),
        dq=None if any(v is None for v in velocities) else np.array(velocities),
        source=source,
    )


def read_motion(
    path: str | os.PathLike[str], arm: SoftArm, *, joint_topic: str | None = None
) -> RunRecording:
    """A recording's motion, for a viewer: a run softmpc wrote, whole
    (:func:`~softmpc.io.mcap_log.read_recording`), or any other recording's joint topic
    (chosen and matched to ``arm``'s coordinates as :func:`read_record` does) as t and q.

    Raises:
        DataError: as :func:`read_record`, without the input topic's rules.
    """
    with RecordingReader(path) as reader:
        if reader.metadata():
            return read_recording(path)
        joints = _joint_topic(reader, joint_topic)
        expected = topics.coordinate_names(arm)
        stamps, q = [], []
        for _, _, message in reader.messages([joints]):
            stamps.append(ros.stamp_of(message))
            q.append(
                np.asarray(message.position, float)[_joints(message, expected, joints, reader.name)]
            )
    if not stamps:
        raise DataError(f"{reader.name}: no messages on {joints}")
    return RunRecording(t=_times(stamps), names=tuple(expected), q=np.array(q))


def _times(stamps: list[int]) -> np.ndarray:
    """Stamps [ns] as times [s] from the whole second of the first (module docstring)."""
    origin = stamps[0] // 1_000_000_000 * 1_000_000_000
    return np.array([ros.seconds(stamp - origin) for stamp in stamps])


def _listing(reader: RecordingReader) -> str:
    return ", ".join(f"{t} ({k})" for t, k in sorted(reader.topics.items())) or "none"


def _joint_topic(reader: RecordingReader, name: str | None) -> str:
    if name is not None:
        _require(reader, name, (ros.JOINT_STATE,), "joint topic")
        return name
    if reader.topics.get(topics.JOINT_STATES) == ros.JOINT_STATE:
        return topics.JOINT_STATES
    found = sorted(t for t, kind in reader.topics.items() if kind == ros.JOINT_STATE)
    if len(found) == 1:
        return found[0]
    if not found:
        raise DataError(f"{reader.name}: no {ros.JOINT_STATE} topic (topics: {_listing(reader)})")
    raise DataError(
        f"{reader.name}: {len(found)} {ros.JOINT_STATE} topics ({', '.join(found)}) and none "
        f"is {topics.JOINT_STATES}: choose one (joint_topic, --joint-topic)"
    )


def _input_topic(reader: RecordingReader, name: str | None) -> str:
    topic = topics.COMMAND if name is None else name
    _require(reader, topic, INPUT_TYPES, "input topic")
    return topic


def _require(reader: RecordingReader, topic: str, kinds: tuple[str, ...], what: str) -> None:
    if topic not in reader.topics:
        raise DataError(
            f"{reader.name}: no {what} {topic} (topics: {_listing(reader)}); name another "
            f"with --{what.replace(' ', '-')}"
        )
    if reader.topics[topic] not in kinds:
        raise DataError(
            f"{reader.name}: {what} {topic} is {reader.topics[topic]}, expected "
            f"{' or '.join(kinds)}"
        )


def _joints(
    message: Any, expected: list[str], topic: str, source: str, count: int | None = None
) -> np.ndarray:
    """The indices of the arm's coordinates in a JointState (module docstring)."""
    names = [str(name) for name in message.name]
    size = len(message.position) if count is None else count
    if names and all(name in names for name in expected):
        return np.array([names.index(name) for name in expected])
    if size == len(expected) and (not names or len(names) == size):
        return np.arange(size)
    listed = f" ({', '.join(names)})" if names else ""
    raise DataError(
        f"{source}: {topic} has {size} joints{listed}, the arm has {len(expected)} "
        f"coordinates ({', '.join(expected)}): wrong joint count (data for another arm?)"
    )


def _held(samples: np.ndarray, inputs: np.ndarray, topic: str, source: str) -> np.ndarray:
    """For each sample time, the index of the last input at or before it (-1: none)."""
    back = np.flatnonzero(np.diff(inputs) < 0)
    if back.size:
        k = int(back[0])
        raise DataError(
            f"{source}: the stamps of {topic} go back in time: {ros.seconds(int(inputs[k])):.9g} s "
            f"then {ros.seconds(int(inputs[k + 1])):.9g} s at messages {k} and {k + 1}"
        )
    return np.searchsorted(inputs, samples, side="right") - 1
