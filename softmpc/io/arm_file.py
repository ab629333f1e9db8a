"""Arms in TOML files: ``load_arm(path)``, ``arm_from_mapping(mapping)``, ``save_arm(arm, path)``.

The file format, SI units throughout::

    gravity = [0.0, -9.81, 0.0]      # optional [m/s²], default: along -y for a planar
                                      # arm (the paper's), along -z for a spatial one

    [[segments]]                      # base to tip, at least one
    length = 0.067                    # [m]
    mass = 0.020                      # [kg]
    stiffness = 0.068                 # [N·m/rad]
    damping = 0.0029                  # [N·m·s/rad]
    inertia = 0.0                     # optional [kg·m²]
    radius = 0.008                    # optional, visual and contact only [m]
    spatial = false                   # optional: true for a segment bending in 3-D
                                      # (docs/model.md section 9); an arm is all planar
                                      # or all spatial. A spatial segment's own keys:
    elongation = false                # optional: true adds its elongation e
    stiffness_y = 0.07                # optional [N·m/rad] on by (default: stiffness)
    damping_y = 0.003                 # optional [N·m·s/rad] on ḃy (default: damping)
    axial_stiffness = 2.0             # optional [N·m] on e (with elongation)
    axial_damping = 0.05              # optional [N·m·s] on ė (with elongation)
    axial_inertia = 0.0               # optional [kg·m²] about the chord

    [segments.actuator]               # optional; every segment or none, of one type
    type = "pressure_lag"             # or "valve_chamber"
    gain = 1e-6                       # [N·m/Pa]; the other fields of PressureLag or
    p_max = 150e3                     # ValveChamber (SI units), omitted ones default
    chamber_angles = [0.0, 2.0944, 4.1888]  # optional, spatial segments: the chambers'
    chamber_radius = 0.008            # angles [rad] (the same on every segment) and
                                      # distance from the backbone [m] (docs/model.md)

    [[segments.viscoelastic]]         # optional; one table per Maxwell branch of the segment
    stiffness = 0.03                  # [N·m/rad]
    time_constant = 0.2               # [s]

    [[tendons]]                       # optional, instead of actuator tables: one per
    offsets = [0.005, 0.005]          # tendon, its offset in each segment [m] (signed
    friction = 0.1                    # planar, [dx, dy] spatial; 0: not there), the
    tension_max = 10.0                # capstan μ, the largest tension [N] and the lag
    tau = 0.02                        # [s] (the same for every tendon; docs/actuation.md)

    [[environment]]                   # optional; what the arm touches in its runs, the
    type = "plane"                    # tables of a scene file (softmpc.io.scene_file),
    point = [0.07, 0.0, 0.0]          # read by load_arm_environment
    normal = [-1.0, 0.0, 0.0]

Without actuator tables the arm has the ideal torque input; without viscoelastic tables a
segment is the spring and damper alone (:attr:`softmpc.model.arm.Segment.viscoelastic`).
The arm itself (:func:`load_arm`) is the same with or without ``[[environment]]`` tables,
which are checked all the same.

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

import numpy as np

from softmpc._validation import check_keys, did_you_mean
from softmpc.errors import ConfigError, SoftMPCError
from softmpc.model.actuators import Actuator, PressureLag, Tendons, ValveChamber
from softmpc.model.arm import Segment, SoftArm

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["arm_from_mapping", "arm_to_toml", "load_arm", "load_arm_environment", "save_arm"]

TOP_LEVEL_KEYS = ("environment", "gravity", "segments", "tendons")
SEGMENT_KEYS = (*(f.name for f in fields(Segment)), "actuator")
BRANCH_KEYS = ("stiffness", "time_constant")
"""The keys of a ``[[segments.viscoelastic]]`` table (both required)."""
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
    "stiffness_y": "N·m/rad",
    "damping_y": "N·m·s/rad",
    "axial_stiffness": "N·m",
    "axial_damping": "N·m·s",
    "axial_inertia": "kg·m²",
}

_SWITCHES = ("spatial", "elongation")
"""A segment's keys that are true or false (a spatial segment, one that elongates)."""

_SPATIAL_KEYS = (
    "elongation",
    "stiffness_y",
    "damping_y",
    "axial_stiffness",
    "axial_damping",
    "axial_inertia",
)
"""The keys a spatial segment writes (``spatial = true`` first); a planar one has none."""

ACTUATORS: dict[str, type[PressureLag] | type[ValveChamber]] = {
    "pressure_lag": PressureLag,
    "valve_chamber": ValveChamber,
}
"""The actuator types of an arm file's ``[segments.actuator]`` tables."""

_ACTUATOR_UNITS = {
    "gain": "N·m/Pa",
    "gain_q": "N·m/(Pa·rad)",
    "p_min": "Pa",
    "p_max": "Pa",
    "tau_up": "s",
    "tau_down": "s",
    "delay": "s",
    "conductance": "m³/(s·Pa)",
    "critical_ratio": "1",
    "supply_pressure": "Pa",
    "volume": "m³",
    "volume_slope": "m³/rad",
    "polytropic_index": "1",
    "temperature": "K",
    "atmosphere": "Pa",
    "chamber_radius": "m",
}


_SHARED_KEYS = ("antagonistic", "delay", "chamber_angles")
"""Actuator fields that hold for the whole arm, so every segment must give the same value."""

_SIZING = ("n", "segment_layout")
"""Actuator fields set when it is sized for its arm, not written in arm files."""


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
    data = _toml(p, text)
    try:
        return arm_from_mapping(data)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def load_arm_environment(path: str | PathLike[str]) -> tuple[Any, ...]:
    """The ``[[environment]]`` tables of an arm file: the fixed shapes and free objects its
    runs take (:func:`softmpc.io.scene_file.environment_from_tables`), in the file's order;
    empty when it has none.

    Raises:
        ConfigError: as :func:`load_arm` (the arm is checked too).
    """
    from softmpc.io.scene_file import environment_from_tables

    p = Path(path)
    load_arm(p)
    try:
        data = _toml(p, p.read_bytes())
        return environment_from_tables(data.get("environment", []))
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def _toml(p: Path, text: bytes) -> dict[str, Any]:
    try:
        return tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: arm file is not UTF-8 text") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc


def arm_from_mapping(mapping: Mapping[str, Any]) -> SoftArm:
    """Build a :class:`SoftArm` from a mapping with the layout of the TOML file.

    Args:
        mapping: ``{"gravity": [gx, gy, gz] (optional), "segments": [{...}, ...],
            "environment": [{...}, ...] (optional, checked, not part of the arm)}``.

    Returns:
        The arm.

    Raises:
        ConfigError: unknown or missing keys, wrong types, strings with units, out-of-range
            values; the message names the field, e.g. ``segments[1].mass``.
    """
    if not isinstance(mapping, Mapping):
        raise ConfigError(f"an arm must be a table, got {type(mapping).__name__}")
    check_keys(mapping, TOP_LEVEL_KEYS, "")
    if "environment" in mapping:
        from softmpc.io.scene_file import environment_from_tables

        environment_from_tables(mapping["environment"])  # checked here, read by the run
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
    actuator: Actuator | None = _actuator([raw.get("actuator") for raw in raw_segments])
    if "tendons" in mapping:
        if actuator is not None:
            raise ConfigError(
                "tendons: an arm has one actuator: give [[tendons]] or [segments.actuator] "
                "tables, not both"
            )
        actuator = _tendons(mapping["tendons"])
    # Without gravity, the arm's kind's default (along -y planar, -z spatial).
    gravity = {"gravity": _gravity(mapping["gravity"])} if "gravity" in mapping else {}
    try:
        return SoftArm(segments=segments, actuator=actuator, **gravity)
    except SoftMPCError as exc:
        field = "gravity" if str(exc).startswith("gravity") else "segments"
        raise ConfigError(f"{field}: {exc}") from exc


def _segment(i: int, raw: Mapping[str, Any]) -> Segment:
    where = f"segments[{i}]"
    check_keys(raw, SEGMENT_KEYS, f"{where}.")
    missing = [k for k in REQUIRED_SEGMENT_KEYS if k not in raw]
    if missing:
        raise ConfigError(f"{where} is missing {', '.join(missing)} (SI units)")
    values: dict[str, Any] = {
        key: _number(raw[key], f"{where}.{key}", _UNITS[key])
        for key in raw
        if key not in ("actuator", "viscoelastic", *_SWITCHES)
    }
    for key in _SWITCHES:
        if key in raw:
            if not isinstance(raw[key], bool):
                raise ConfigError(f"{where}.{key} must be true or false, got {raw[key]!r}")
            values[key] = raw[key]
    if "viscoelastic" in raw:
        values["viscoelastic"] = _branches(raw["viscoelastic"], f"{where}.viscoelastic")
    try:
        return Segment(**values)
    except SoftMPCError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _branches(tables: object, where: str) -> tuple[tuple[float, float], ...]:
    """A segment's ``[[segments.viscoelastic]]`` tables as (stiffness, time_constant) pairs."""
    if not isinstance(tables, list) or not all(isinstance(t, Mapping) for t in tables):
        raise ConfigError(
            f"{where} must be an array of tables ([[segments.viscoelastic]], one per branch), "
            f"got {type(tables).__name__}"
        )
    pairs = []
    for j, table in enumerate(tables):
        at = f"{where}[{j}]"
        check_keys(table, BRANCH_KEYS, f"{at}.")
        missing = [k for k in BRANCH_KEYS if k not in table]
        if missing:
            raise ConfigError(f"{at} is missing {', '.join(missing)} (SI units)")
        pairs.append(
            (
                _number(table["stiffness"], f"{at}.stiffness", "N·m/rad"),
                _number(table["time_constant"], f"{at}.time_constant", "s"),
            )
        )
    return tuple(pairs)


def _actuator(tables: list[object]) -> PressureLag | ValveChamber | None:
    """The arm's actuator from its segments' tables (None if no segment has one)."""
    if all(t is None for t in tables):
        return None
    per_segment: list[dict[str, Any]] = []
    kind: str | None = None
    for i, table in enumerate(tables):
        where = f"segments[{i}].actuator"
        if not isinstance(table, Mapping):
            raise ConfigError(
                f"{where} must be a table ([segments.actuator]) when another segment has "
                f"one (every segment or none), got {type(table).__name__}"
            )
        name = table.get("type")
        if name not in ACTUATORS:
            hint = did_you_mean(name, ACTUATORS) if isinstance(name, str) else ""
            raise ConfigError(
                f"{where}.type must be one of {', '.join(map(repr, ACTUATORS))}, got {name!r}{hint}"
            )
        if kind is not None and name != kind:
            raise ConfigError(
                f"{where}.type must be the same for every segment, got {name!r} after {kind!r}"
            )
        kind = name
        cls = ACTUATORS[name]
        valid = ("type", *(f.name for f in fields(cls) if f.init and f.name not in _SIZING))
        check_keys(table, valid, f"{where}.")
        values: dict[str, Any] = {}
        for key, value in table.items():
            if key == "type":
                continue
            if key == "antagonistic":
                if not isinstance(value, bool):
                    raise ConfigError(f"{where}.antagonistic must be true or false, got {value!r}")
                values[key] = value
            elif key == "chamber_angles":
                values[key] = _angles(value, f"{where}.{key}")
            else:
                values[key] = _number(value, f"{where}.{key}", _ACTUATOR_UNITS[key])
        try:
            cls(**values)
        except SoftMPCError as exc:
            raise ConfigError(f"{where}: {exc}") from exc
        per_segment.append(values)
    assert kind is not None  # every table was checked above
    cls = ACTUATORS[kind]
    defaults = cls()
    combined: dict[str, Any] = {}
    for key in {k for values in per_segment for k in values}:
        column = [values.get(key, getattr(defaults, key)) for values in per_segment]
        if key in _SHARED_KEYS:
            if len(set(column)) > 1:
                raise ConfigError(
                    f"segments[*].actuator.{key} must be the same for every segment, got {column}"
                )
            combined[key] = column[0]
        else:
            combined[key] = tuple(column)
    try:
        return cls(**combined)
    except SoftMPCError as exc:
        raise ConfigError(f"segments[*].actuator: {exc}") from exc


_TENDON_UNITS = {"friction": "-", "tension_max": "N", "tau": "s", "slip_length": "m"}
"""The fields of a ``[[tendons]]`` table besides ``offsets``, with their units."""


def _tendons(tables: object) -> Tendons:
    """The arm's :class:`Tendons` from its ``[[tendons]]`` tables (one per tendon)."""
    if (
        not isinstance(tables, list)
        or not all(isinstance(t, Mapping) for t in tables)
        or not tables
    ):
        raise ConfigError(
            "tendons must be a non-empty array of tables ([[tendons]], one per tendon), got "
            f"{tables!r}"
        )
    offsets: list[object] = []
    columns: dict[str, list[float]] = {key: [] for key in _TENDON_UNITS}
    defaults = {"friction": 0.0, "tension_max": 10.0, "tau": 0.0, "slip_length": 1e-4}
    for j, table in enumerate(tables):
        where = f"tendons[{j}]"
        check_keys(table, ("offsets", *_TENDON_UNITS), f"{where}.")
        if "offsets" not in table:
            raise ConfigError(f"{where}.offsets is missing: each tendon's offset per segment [m]")
        raw = table["offsets"]
        if not isinstance(raw, list) or not raw:
            raise ConfigError(
                f"{where}.offsets must be an array with one offset per segment [m], got {raw!r}"
            )
        row: list[object] = []
        for i, value in enumerate(raw):
            name = f"{where}.offsets[{i}]"
            if isinstance(value, list):
                row.append(tuple(_number(v, f"{name}[{k}]", "m") for k, v in enumerate(value)))
            else:
                row.append(_number(value, name, "m"))
        offsets.append(row)
        for key, unit in _TENDON_UNITS.items():
            value = table.get(key, defaults[key])
            columns[key].append(_number(value, f"{where}.{key}", unit))
    for key in ("tau", "slip_length"):
        if len(set(columns[key])) > 1:
            raise ConfigError(
                f"tendons[*].{key} must be the same for every tendon, got {columns[key]}"
            )
    try:
        return Tendons(
            offsets, friction=tuple(columns["friction"]),
            tension_max=tuple(columns["tension_max"]), tau=columns["tau"][0],
            slip_length=columns["slip_length"][0],
        )  # fmt: skip
    except SoftMPCError as exc:
        raise ConfigError(f"tendons: {exc}") from exc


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


def _angles(value: object, name: str) -> tuple[float, ...]:
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise ConfigError(f"{name} must be an array of numbers [rad], got {value!r}")
    return tuple(_number(v, f"{name}[{k}]", "rad") for k, v in enumerate(value))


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


def arm_to_toml(arm: SoftArm, header: str = "") -> str:
    """The TOML text of ``arm`` (the format above), which :func:`load_arm` reads back exactly.

    Every number is written with ``repr`` (the shortest text that reads back as the same
    float); an actuator is written as one ``[segments.actuator]`` table per segment,
    tendons as one ``[[tendons]]`` table per tendon.

    Args:
        arm: the arm.
        header: comment lines to start the file with (without the leading ``#``).

    Raises:
        ConfigError: an actuator that arm files cannot describe (not one of
            :data:`ACTUATORS`, nor Tendons).
    """
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    g = arm.gravity
    lines += [f"gravity = [{g[0]!r}, {g[1]!r}, {g[2]!r}]  # [m/s²]", ""]
    actuator = arm.actuator
    kind = None
    tendons = actuator if isinstance(actuator, Tendons) else None
    if tendons is not None:
        actuator = None  # written as [[tendons]] tables after the segments
    if actuator is not None:
        kind = next((k for k, cls in ACTUATORS.items() if isinstance(actuator, cls)), None)
        if kind is None or not isinstance(actuator, (PressureLag, ValveChamber)):
            raise ConfigError(
                f"an arm file cannot describe a {type(actuator).__name__} actuator (known: "
                f"{', '.join(ACTUATORS)})"
            )
    for i, seg in enumerate(arm.segments):
        lines.append("[[segments]]")
        for f in fields(Segment):
            if f.name in _UNITS and f.name not in _SPATIAL_KEYS:
                lines.append(f"{f.name} = {float(getattr(seg, f.name))!r}  # [{_UNITS[f.name]}]")
        if seg.spatial:
            lines.append("spatial = true")
            lines.append(f"elongation = {'true' if seg.elongation else 'false'}")
            for name in _SPATIAL_KEYS[1:]:
                if getattr(seg, name) is not None:
                    value = float(getattr(seg, name))
                    lines.append(f"{name} = {value!r}  # [{_UNITS[name]}]")
        for stiffness, time_constant in seg.viscoelastic:
            lines += ["", "[[segments.viscoelastic]]", f"stiffness = {stiffness!r}  # [N·m/rad]"]
            lines.append(f"time_constant = {time_constant!r}  # [s]")
        if actuator is not None:
            lines += ["", "[segments.actuator]", f'type = "{kind}"']
            for f in fields(actuator):
                value = getattr(actuator, f.name)
                if not f.init or f.name in _SIZING or value is None:
                    continue
                if f.name == "chamber_angles":
                    lines.append(f"{f.name} = [{', '.join(map(repr, value))}]  # [rad]")
                    continue
                if isinstance(value, tuple):
                    value = value[i]
                if isinstance(value, bool):
                    lines.append(f"{f.name} = {'true' if value else 'false'}")
                else:
                    unit = _ACTUATOR_UNITS[f.name]
                    lines.append(f"{f.name} = {float(value)!r}  # [{unit}]")
        lines.append("")
    if tendons is not None:
        lines += _tendon_tables(tendons)
    return "\n".join(lines)


def _tendon_tables(tendons: Tendons) -> list[str]:
    """The ``[[tendons]]`` tables of ``tendons``, one per tendon, every field written."""
    m = tendons.n_tendons
    per_tendon = {
        key: np.broadcast_to(np.asarray(getattr(tendons, key), dtype=float), (m,))
        for key in ("friction", "tension_max")
    }
    lines = []
    rows: tuple[tuple[Any, ...], ...] = tendons.offsets  # type: ignore[assignment]
    for j, row in enumerate(rows):
        if isinstance(row[0], tuple):
            text = ", ".join(f"[{float(a)!r}, {float(b)!r}]" for a, b in row)
        else:
            text = ", ".join(repr(float(v)) for v in row)
        lines += ["[[tendons]]", f"offsets = [{text}]  # [m]"]
        for key, values in per_tendon.items():
            lines.append(f"{key} = {float(values[j])!r}  # [{_TENDON_UNITS[key]}]")
        lines.append(f"tau = {float(tendons.tau)!r}  # [s]")
        lines.append(f"slip_length = {float(tendons.slip_length)!r}  # [m]")
        lines.append("")
    return lines


def save_arm(
    arm: SoftArm, path: str | PathLike[str], *, header: str = "", force: bool = True
) -> Path:
    """Write ``arm`` to a TOML file atomically (:func:`arm_to_toml`); returns the path.

    Raises:
        OutputExistsError: the file exists and ``force`` is false.
        ConfigError: as :func:`arm_to_toml`.
    """
    from softmpc._atomic import staged_file

    text = arm_to_toml(arm, header)
    target = Path(path)
    with staged_file(target, force=force) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return target
