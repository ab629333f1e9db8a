"""Arms from TOML files: ``load_arm(path)`` and ``arm_from_mapping(mapping)``.

The file format, SI units throughout::

    gravity = [0.0, -9.81, 0.0]      # optional [m/s²], default: the paper's (along -y)

    [[segments]]                      # base to tip, at least one
    length = 0.067                    # [m]
    mass = 0.020                      # [kg]
    stiffness = 0.068                 # [N·m/rad]
    damping = 0.0029                  # [N·m·s/rad]
    inertia = 0.0                     # optional [kg·m²]
    radius = 0.008                    # optional, visual only [m]

Every problem is a :class:`softmpc.ConfigError` whose message names the field
(``segments[1].mass``): unknown keys (with the closest valid key), missing fields, wrong
types, values written as strings with units (``"67 mm"``), no segments, bad TOML syntax.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Mapping
from dataclasses import MISSING, fields
from os import PathLike
from pathlib import Path
from typing import Any

from softmpc._validation import check_keys
from softmpc.errors import ConfigError, SoftMPCError
from softmpc.model.arm import PAPER_ARM, Segment, SoftArm

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["arm_from_mapping", "load_arm"]

TOP_LEVEL_KEYS = ("gravity", "segments")
SEGMENT_KEYS = tuple(f.name for f in fields(Segment))
REQUIRED_SEGMENT_KEYS = tuple(
    f.name for f in fields(Segment) if f.default is MISSING and f.default_factory is MISSING
)

_UNITS = {
    "length": "m",
    "mass": "kg",
    "stiffness": "N·m/rad",
    "damping": "N·m·s/rad",
    "inertia": "kg·m²",
    "radius": "m",
}


def load_arm(path: str | PathLike[str]) -> SoftArm:
    """Read a :class:`SoftArm` from a TOML file.

    Args:
        path: the TOML file (format in this module's docstring).

    Returns:
        The arm.

    Raises:
        ConfigError: the file is missing, is not valid TOML, or describes no valid arm;
            the message starts with the file name and names the field.
    """
    p = Path(path)
    try:
        text = p.read_bytes()
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: arm file not found") from exc
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read arm file: {exc.strerror}") from exc
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: arm file is not UTF-8 text") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc
    try:
        return arm_from_mapping(data)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def arm_from_mapping(mapping: Mapping[str, Any]) -> SoftArm:
    """Build a :class:`SoftArm` from a mapping with the layout of the TOML file.

    Args:
        mapping: ``{"gravity": [gx, gy, gz] (optional), "segments": [{...}, ...]}``.

    Returns:
        The arm.

    Raises:
        ConfigError: unknown or missing keys, wrong types, strings with units, out-of-range
            values; the message names the field, e.g. ``segments[1].mass``.
    """
    if not isinstance(mapping, Mapping):
        raise ConfigError(f"an arm must be a table, got {type(mapping).__name__}")
    check_keys(mapping, TOP_LEVEL_KEYS, "")
    if "segments" not in mapping:
        raise ConfigError("missing [[segments]]: an arm needs at least one segment")
    raw_segments = mapping["segments"]
    if not isinstance(raw_segments, list) or not all(isinstance(s, Mapping) for s in raw_segments):
        raise ConfigError(
            f"segments must be an array of tables ([[segments]]), got {type(raw_segments).__name__}"
        )
    if not raw_segments:
        raise ConfigError("segments is empty: an arm needs at least one segment")
    segments = tuple(_segment(i, raw) for i, raw in enumerate(raw_segments))
    gravity = _gravity(mapping.get("gravity", PAPER_ARM.gravity))
    try:
        return SoftArm(segments=segments, gravity=gravity)
    except SoftMPCError as exc:
        raise ConfigError(f"gravity: {exc}") from exc


def _segment(i: int, raw: Mapping[str, Any]) -> Segment:
    where = f"segments[{i}]"
    check_keys(raw, SEGMENT_KEYS, f"{where}.")
    missing = [k for k in REQUIRED_SEGMENT_KEYS if k not in raw]
    if missing:
        raise ConfigError(f"{where} is missing {', '.join(missing)} (SI units)")
    values = {key: _number(raw[key], f"{where}.{key}", _UNITS[key]) for key in raw}
    try:
        return Segment(**values)
    except SoftMPCError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


_UNIT_STRING = re.compile(r"^\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([A-Za-z]+)\s*$")
_TO_SI = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "g": 1e-3, "kg": 1.0}


def _number(value: object, name: str, unit: str) -> float:
    if isinstance(value, str):
        raise ConfigError(
            f"{name} must be a number in SI units [{unit}], got the string {value!r}; "
            f"write SI floats without units, {_si_hint(value)}"
        )
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            f"{name} must be a number in SI units [{unit}], got {type(value).__name__} {value!r}"
        )
    return float(value)


def _gravity(value: object) -> tuple[float, float, float]:
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(f"gravity must be an array of 3 numbers [m/s²], got {value!r}")
    gx, gy, gz = (_number(v, f"gravity[{k}]", "m/s²") for k, v in enumerate(value))
    return (gx, gy, gz)


def _si_hint(text: str) -> str:
    """'67 mm' -> 'e.g. 0.067 for 67 mm'; a generic example when the unit is unknown."""
    match = _UNIT_STRING.match(text)
    if match and match.group(2) in _TO_SI:
        si = float(match.group(1)) * _TO_SI[match.group(2)]
        return f"e.g. {si:g} for {text.strip()}"
    return "e.g. 0.067 for 67 mm"
