"""Scenes in TOML files: the environment of a run (``load_scene``, ``environment_from_tables``).

The file format, SI units throughout; the items keep the file's order::

    [[environment]]
    type = "plane"                    # plane, sphere, cylinder, box or object
    point = [0.0, 0.0, 0.0]           # [m]
    normal = [0.0, 1.0, 0.0]          # any non-zero length
    friction = 0.5                    # optional, as are stiffness [N/m^1.5],
                                      # damping [s/m] and slip_velocity [m/s]
    [[environment]]
    type = "box"
    center = [0.1, 0.05, 0.0]         # [m]
    half_extents = [0.02, 0.02, 0.02] # [m]
    rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]   # optional, its axes as columns

    [[environment]]
    type = "object"                   # a free rigid body
    mass = 0.05                       # [kg]
    inertia = [1e-5, 1e-5, 1e-5]      # optional [kg·m²]: principal moments or a 3x3
    position = [0.1, 0.2, 0.0]        # optional start [m] (default: the shape's centre)
    rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]   # optional start
    velocity = [0.0, 0.0, 0.0]        # optional [m/s], as is angular_velocity [rad/s]
    [environment.shape]               # a sphere, box or finite cylinder, as above
    type = "sphere"
    center = [0.1, 0.2, 0.0]
    radius = 0.01

A sphere has ``center`` and ``radius``; a cylinder ``center``, ``axis``, ``radius`` and
optionally ``length`` (infinite without). Every problem is a :class:`softmpc.ConfigError`
whose message names the field (``environment[1].radius``): unknown keys (with the closest
valid one), missing fields, wrong types, values written as strings with units.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

from softmpc._validation import check_keys, did_you_mean
from softmpc.errors import ConfigError, SoftMPCError
from softmpc.io.arm_file import _number
from softmpc.model.contact.shapes import (
    Box,
    Cylinder,
    EnvironmentItem,
    Plane,
    RigidObject,
    Sphere,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["environment_from_tables", "load_scene"]

_LAW = ("friction", "stiffness", "damping", "slip_velocity")

PRIMITIVES: dict[str, tuple[type, tuple[str, ...], tuple[str, ...]]] = {
    # type: (class, required keys, optional keys)
    "plane": (Plane, ("point", "normal"), _LAW),
    "sphere": (Sphere, ("center", "radius"), _LAW),
    "cylinder": (Cylinder, ("center", "axis", "radius"), ("length", *_LAW)),
    "box": (Box, ("center", "half_extents"), ("rotation", *_LAW)),
}
"""The fixed shapes of a scene's ``[[environment]]`` tables."""

_OBJECT_KEYS = (
    "type",
    "mass",
    "inertia",
    "position",
    "rotation",
    "velocity",
    "angular_velocity",
    "shape",
)

_UNITS = {
    "point": "m",
    "center": "m",
    "normal": "1",
    "axis": "1",
    "radius": "m",
    "length": "m",
    "half_extents": "m",
    "rotation": "1",
    "friction": "1",
    "stiffness": "N/m^1.5",
    "damping": "s/m",
    "slip_velocity": "m/s",
    "mass": "kg",
    "inertia": "kg·m²",
    "position": "m",
    "velocity": "m/s",
    "angular_velocity": "rad/s",
}


def load_scene(path: str | PathLike[str]) -> tuple[EnvironmentItem, ...]:
    """Read a scene's environment from a TOML file (the format in this module's docstring).

    Returns:
        The fixed shapes and free objects, in the file's order.

    Raises:
        ConfigError: the file is missing, is not valid TOML, or describes no valid scene;
            the message starts with the file name and names the field.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_bytes().decode("utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: scene file not found") from exc
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read scene file: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: scene file is not UTF-8 text") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc
    try:
        check_keys(data, ("environment",), "")
        return environment_from_tables(data.get("environment", []))
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def environment_from_tables(tables: object) -> tuple[EnvironmentItem, ...]:
    """The environment from a list of ``[[environment]]`` tables (as read from TOML).

    Raises:
        ConfigError: the message names the field, e.g. ``environment[1].radius``.
    """
    if not isinstance(tables, list) or not all(isinstance(t, Mapping) for t in tables):
        raise ConfigError(
            f"environment must be an array of tables ([[environment]]), got {type(tables).__name__}"
        )
    return tuple(_item(table, f"environment[{i}]") for i, table in enumerate(tables))


def _item(table: Mapping[str, Any], where: str) -> EnvironmentItem:
    kind = table.get("type")
    if kind == "object":
        return _object(table, where)
    return _primitive(table, where)


def _primitive(table: Mapping[str, Any], where: str, *, allowed: Sequence[str] = ()) -> Any:
    kind = table.get("type")
    options = tuple(allowed) or (*PRIMITIVES, "object")
    if kind not in PRIMITIVES or (allowed and kind not in allowed):
        hint = did_you_mean(kind, options) if isinstance(kind, str) else ""
        raise ConfigError(
            f"{where}.type must be one of {', '.join(map(repr, options))}, got {kind!r}{hint}"
        )
    cls, required, optional = PRIMITIVES[kind]
    check_keys(table, ("type", *required, *optional), f"{where}.")
    missing = [k for k in required if k not in table]
    if missing:
        raise ConfigError(f"{where} ({kind}) is missing {', '.join(missing)} (SI units)")
    values = {key: _value(table[key], f"{where}.{key}", key) for key in table if key != "type"}
    try:
        return cls(**values)
    except SoftMPCError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _object(table: Mapping[str, Any], where: str) -> RigidObject:
    check_keys(table, _OBJECT_KEYS, f"{where}.")
    for key in ("mass", "shape"):
        if key not in table:
            raise ConfigError(f"{where} (object) is missing {key}")
    shape = table["shape"]
    if not isinstance(shape, Mapping):
        raise ConfigError(
            f"{where}.shape must be a table ([environment.shape]), got {type(shape).__name__}"
        )
    body = _primitive(shape, f"{where}.shape", allowed=("sphere", "box", "cylinder"))
    values = {
        key: _value(table[key], f"{where}.{key}", key)
        for key in ("mass", "inertia", "velocity", "angular_velocity")
        if key in table
    }
    position = (
        _value(table["position"], f"{where}.position", "position")
        if ("position" in table)
        else None
    )
    rotation = (
        _value(table["rotation"], f"{where}.rotation", "rotation")
        if ("rotation" in table)
        else None
    )
    if rotation is not None:
        values["pose"] = (position if position is not None else body.center, rotation)
    elif position is not None:
        values["pose"] = position
    try:
        return RigidObject(body, **values)
    except SoftMPCError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _value(value: object, name: str, key: str) -> Any:
    """A number, or a (nested) array of numbers, in SI units."""
    if isinstance(value, list):
        return [_value(v, f"{name}[{k}]", key) for k, v in enumerate(value)]
    return _number(value, name, _UNITS[key])
