"""ROS 2 messages by their ROS 2 definitions, built and encoded without a ROS installation.

The message types softmpc writes and reads are standard ROS 2 interfaces
(``sensor_msgs``, ``std_msgs``, ``geometry_msgs``, ``visualization_msgs``) as the typestore
of `rosbags <https://gitlab.com/ternaris/rosbags>`_ holds them for ROS 2 Jazzy
(:data:`STORE`): their classes, their ``.msg`` definitions (the ``ros2msg`` schema text
that MCAP files and Foxglove's WebSocket protocol carry beside each channel) and the CDR
serializer, generated code rather than an interpreter of the definitions. Any ROS 2
distribution reads them back: the definitions travel with the data.

Times are ROS stamps: integer nanoseconds (``builtin_interfaces/Time``: ``sec`` and
``nanosec``), :func:`nanoseconds` of a time in seconds. A time that is a whole number of
nanoseconds (every multiple of a 1 ms period) reads back as the same float to the last bit
but one (:func:`seconds` returns the float nearest the stamp).

Importing this module imports rosbags; ``import softmpc`` does not import it.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc.errors import MissingDependencyError

try:
    from rosbags.typesys import Stores, get_typestore
except ImportError as exc:
    raise MissingDependencyError(
        "ROS 2 messages need the rosbags package: pip install 'softmpc[ros]'"
    ) from exc

__all__ = [
    "ARROW",
    "JOINT_STATE",
    "LINE_STRIP",
    "MARKER_ARRAY",
    "MULTI_ARRAY",
    "POINT_STAMPED",
    "SCALAR",
    "SPHERE_LIST",
    "STORE",
    "decode",
    "definition",
    "encode",
    "joint_state",
    "marker",
    "marker_array",
    "multi_array",
    "multi_array_values",
    "nanoseconds",
    "point_stamped",
    "scalar",
    "seconds",
    "stamp_of",
    "typestore",
]

STORE = "ROS2_JAZZY"
"""The rosbags typestore whose standard message definitions softmpc writes."""

JOINT_STATE = "sensor_msgs/msg/JointState"
"""Named joints' positions [rad or m], velocities and efforts, with a header stamp."""
MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
"""float64 values with a layout of labelled dimensions; no header."""
SCALAR = "std_msgs/msg/Float64"
"""One float64; no header."""
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
"""A point (x, y, z) [m] in a frame, with a header stamp."""
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
"""Markers that RViz and Foxglove's 3D panel draw."""

ARROW = 0
"""``visualization_msgs/Marker`` type ARROW (two points: tail, head)."""
LINE_STRIP = 4
"""``visualization_msgs/Marker`` type LINE_STRIP (a polyline)."""
SPHERE_LIST = 7
"""``visualization_msgs/Marker`` type SPHERE_LIST (a sphere at each point)."""


@functools.cache
def typestore() -> Any:
    """The rosbags typestore of :data:`STORE` (made once)."""
    return get_typestore(getattr(Stores, STORE))


@functools.cache
def definition(msgtype: str) -> str:
    """The ``ros2msg`` definition of ``msgtype``: its ``.msg`` text, then each type it uses.

    The format of ``ros2 bag``'s MCAP schemas: the type's fields, then a line of 80 ``=``
    and ``MSG: package/Type`` before each nested type's fields.
    """
    text: str = typestore().generate_msgdef(msgtype, ros_version=2)[0]
    return text


def encode(message: Any, msgtype: str) -> bytes:
    """``message`` serialized as CDR (little endian), the bytes a ROS 2 publisher sends."""
    return bytes(typestore().serialize_cdr(message, msgtype))


def decode(data: bytes | memoryview, msgtype: str) -> Any:
    """CDR bytes of ``msgtype`` as its message object (the inverse of :func:`encode`)."""
    return typestore().deserialize_cdr(data, msgtype)


def nanoseconds(t: float) -> int:
    """A time [s] as an integer stamp [ns] (rounded to the nearest nanosecond)."""
    return round(float(t) * 1e9)


def seconds(ns: int) -> float:
    """A stamp [ns] as a time [s]: the float nearest to it."""
    return int(ns) / 1_000_000_000  # int / int: correctly rounded, also past 2**53 ns


def stamp_of(message: Any) -> int:
    """The ``header.stamp`` of a stamped message as nanoseconds."""
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _types() -> Any:
    return typestore().types


def _header(ns: int, frame: str) -> Any:
    types = _types()
    stamp = types["builtin_interfaces/msg/Time"](
        sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000
    )
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def _floats(values: npt.ArrayLike | None) -> np.ndarray:
    return np.empty(0) if values is None else np.ascontiguousarray(values, dtype=np.float64)


def joint_state(
    ns: int,
    names: Sequence[str],
    position: npt.ArrayLike | None,
    velocity: npt.ArrayLike | None = None,
    effort: npt.ArrayLike | None = None,
    frame: str = "",
) -> Any:
    """A ``sensor_msgs/JointState``: one entry per joint, empty arrays where unknown."""
    return _types()[JOINT_STATE](
        header=_header(ns, frame),
        name=list(names),
        position=_floats(position),
        velocity=_floats(velocity),
        effort=_floats(effort),
    )


def multi_array(values: npt.ArrayLike, labels: Sequence[str]) -> Any:
    """A ``std_msgs/Float64MultiArray`` of ``values`` (row-major), one label per dimension.

    A vector (one label) or a table (two labels: rows, columns), its layout's dimensions
    named by ``labels`` with their sizes and strides.
    """
    types = _types()
    array = np.ascontiguousarray(values, dtype=np.float64)
    if array.ndim != len(labels):
        raise ValueError(f"{array.ndim}-dimensional values with {len(labels)} labels")
    dims, stride = [], array.size
    for label, size in zip(labels, array.shape, strict=True):
        dims.append(
            types["std_msgs/msg/MultiArrayDimension"](label=label, size=size, stride=stride)
        )
        stride //= max(size, 1)
    layout = types["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0)
    return types[MULTI_ARRAY](layout=layout, data=array.reshape(-1))


def multi_array_values(message: Any) -> tuple[tuple[str, ...], np.ndarray]:
    """A ``Float64MultiArray``'s dimension labels and data, shaped by its layout.

    A message without dimensions gives its data as a vector, labelled ``("",)``.

    Raises:
        ValueError: a layout whose sizes do not match the data.
    """
    data = np.asarray(message.data, dtype=np.float64)[int(message.layout.data_offset) :]
    dims = list(message.layout.dim)
    if not dims:
        return ("",), data.copy()
    shape = tuple(int(d.size) for d in dims)
    if int(np.prod(shape)) != data.size:
        raise ValueError(f"layout {shape} does not match {data.size} values")
    return tuple(str(d.label) for d in dims), data.reshape(shape).copy()


def scalar(value: float) -> Any:
    """A ``std_msgs/Float64``."""
    return _types()[SCALAR](data=float(value))


def point_stamped(ns: int, frame: str, xyz: npt.ArrayLike) -> Any:
    """A ``geometry_msgs/PointStamped`` at (x, y, z) [m]; a planar (x, y) has z = 0."""
    x, y, z = _xyz(xyz)
    types = _types()
    return types[POINT_STAMPED](
        header=_header(ns, frame), point=types["geometry_msgs/msg/Point"](x=x, y=y, z=z)
    )


def _xyz(values: npt.ArrayLike) -> tuple[float, float, float]:
    v = np.asarray(values, dtype=float).reshape(-1)
    return float(v[0]), float(v[1]), float(v[2]) if v.shape[0] > 2 else 0.0


def marker(
    ns: int,
    frame: str,
    namespace: str,
    marker_id: int,
    kind: int,
    points: npt.ArrayLike,
    width: float,
    rgba: Sequence[float],
) -> Any:
    """A ``visualization_msgs/Marker`` of type ``kind`` through ``points`` (k, 2 or 3) [m].

    ``width`` is the line width or sphere diameter (an arrow's shaft diameter, its head
    twice that) [m]; the pose is the identity, so the points are in ``frame``.
    """
    types = _types()
    point = types["geometry_msgs/msg/Point"]
    vector = types["geometry_msgs/msg/Vector3"]
    if kind == ARROW:
        scale = vector(x=width, y=2.0 * width, z=2.0 * width)
    else:
        scale = vector(x=width, y=width, z=width)
    pose = types["geometry_msgs/msg/Pose"](
        position=point(x=0.0, y=0.0, z=0.0),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    r, g, b, a = (float(c) for c in rgba)
    return types["visualization_msgs/msg/Marker"](
        header=_header(ns, frame),
        ns=namespace,
        id=marker_id,
        type=kind,
        action=0,  # ADD: replaces the marker of the same namespace and id
        pose=pose,
        scale=scale,
        color=types["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a),
        lifetime=types["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
        frame_locked=False,
        points=[point(x=x, y=y, z=z) for x, y, z in map(_xyz, np.atleast_2d(points))],
        colors=[],
        texture_resource="",
        texture=types["sensor_msgs/msg/CompressedImage"](
            header=_header(ns, frame), format="", data=np.empty(0, dtype=np.uint8)
        ),
        uv_coordinates=[],
        text="",
        mesh_resource="",
        mesh_file=types["visualization_msgs/msg/MeshFile"](
            filename="", data=np.empty(0, dtype=np.uint8)
        ),
        mesh_use_embedded_materials=False,
    )


def marker_array(markers: Sequence[Any]) -> Any:
    """A ``visualization_msgs/MarkerArray`` of ``markers``."""
    return _types()[MARKER_ARRAY](markers=list(markers))
