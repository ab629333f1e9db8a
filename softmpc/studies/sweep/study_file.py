"""Study files (TOML, format in docs/sweeps.md): :func:`load_study`, :func:`study_from_mapping`.

Every problem is a :class:`~softmpc.errors.ConfigError` whose message starts with the file
name and names the field: unknown keys, parameters, controllers, scenarios, integrators
and distributions come with the closest valid names.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Mapping
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from softmpc._validation import check_keys, unknown_name
from softmpc.errors import ConfigError
from softmpc.io.arm_file import arm_from_mapping, load_arm
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.studies.sweep.distributions import DISTRIBUTIONS, Distribution
from softmpc.studies.sweep.parameters import ParameterValue
from softmpc.studies.sweep.study import Study, check_point_count

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["load_study", "study_from_mapping"]

_STUDY_KEYS = (
    "name",
    "arm",
    "scenario",
    "controllers",
    "t_final",
    "control_dt",
    "physics_dt",
    "integrator",
    "seed",
)
_TOP_KEYS = ("study", "controllers", "fixed", "grid", "monte_carlo", "output")


def load_study(path: str | PathLike[str], *, arm: SoftArm | None = None) -> Study:
    """Read a study from a TOML file (format in docs/sweeps.md).

    Args:
        path: the study file; an ``arm`` file named in it is relative to the study file.
        arm: an arm that replaces the file's ``study.arm`` (``softmpc sweep --arm``); the
            study is validated with it.

    Returns:
        The validated study (its controllers and integrators have been built once).

    Raises:
        ConfigError: the file is missing or malformed; the message starts with the file
            name and names the field (unknown keys and parameters with close matches).
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: study file not found") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: study file is not UTF-8 text") from exc
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read study file: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc
    try:
        study = study_from_mapping(data, base_dir=p.parent, arm=arm)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc
    return study


def study_from_mapping(
    data: Mapping[str, Any], base_dir: str | PathLike[str] = ".", *, arm: SoftArm | None = None
) -> Study:
    """Build a :class:`Study` from a mapping with the layout of the study file.

    Args:
        data: the parsed file (``tomllib.loads``).
        base_dir: the folder an ``arm`` file name is relative to.
        arm: an arm that replaces ``study.arm`` (which is then not read).

    Returns:
        The validated study (its controllers and integrators have been built once).

    Raises:
        ConfigError: as :func:`load_study`.
    """
    check_keys(data, _TOP_KEYS, "")
    head = _table(data, "study")
    check_keys(head, _STUDY_KEYS, "study.")
    kwargs: dict[str, Any] = {}
    for key in ("name", "scenario", "integrator"):
        if key in head:
            kwargs[key] = _typed(head[key], str, f"study.{key}")
    for key in ("t_final", "control_dt", "physics_dt"):
        if key in head:
            kwargs[key] = _float(head[key], f"study.{key}")
    if "seed" in head:
        kwargs["seed"] = head["seed"]
    if "controllers" in head:
        ctrls = _typed(head["controllers"], list, "study.controllers")
        kwargs["controllers"] = tuple(_typed(c, str, "study.controllers[]") for c in ctrls)
    if arm is not None:
        kwargs["arm"] = arm
    elif "arm" in head:
        kwargs["arm"] = _arm(head["arm"], Path(base_dir))

    kwargs["controller_settings"] = {
        name: dict(_typed(table, dict, f"[controllers.{name}]"))
        for name, table in _table(data, "controllers").items()
    }
    kwargs["fixed"] = {n: _scalar(v, f"fixed.{n}") for n, v in _table(data, "fixed").items()}
    kwargs["grid"] = tuple((n, _axis(v, f"grid.{n}")) for n, v in _table(data, "grid").items())

    mc = _table(data, "monte_carlo")
    check_keys(mc, ("samples", "parameters"), "monte_carlo.")
    if mc:
        kwargs["samples"] = mc.get("samples", 0)
        params = _typed(mc.get("parameters", {}), dict, "monte_carlo.parameters")
        kwargs["distributions"] = tuple(
            (n, _distribution(v, f"monte_carlo.parameters.{n}")) for n, v in params.items()
        )

    out = _table(data, "output")
    check_keys(out, ("heatmap_metric",), "output.")
    if "heatmap_metric" in out:
        kwargs["heatmap_metric"] = _typed(out["heatmap_metric"], str, "output.heatmap_metric")

    study = Study(**kwargs)
    study.check_buildable()
    return study


def _table(data: Mapping[str, Any], key: str) -> dict[str, Any]:
    return _typed(data.get(key, {}), dict, f"[{key}]")


def _typed(value: Any, kind: type, where: str) -> Any:
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise ConfigError(
            f"{where} must be a {kind.__name__}, got {type(value).__name__} {value!r}"
        )
    return value


def _float(value: Any, where: str) -> float:
    number = None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        with contextlib.suppress(OverflowError):  # an integer beyond float's range
            number = float(value)
    if number is None or not math.isfinite(number):
        raise ConfigError(
            f"{where} must be a finite number (SI units), got {type(value).__name__} {value!r}"
        )
    return number


def _scalar(value: Any, where: str) -> ParameterValue:
    """A parameter value: a number (SI units) or a name (``"dp5"``)."""
    return value if isinstance(value, str) else _float(value, where)


def _axis(value: Any, where: str) -> tuple[ParameterValue, ...]:
    """An axis: a list of values or ``{start, stop, num}`` (inclusive linspace)."""
    if isinstance(value, dict):
        check_keys(value, ("start", "stop", "num"), f"{where}.")
        missing = [k for k in ("start", "stop", "num") if k not in value]
        if missing:
            raise ConfigError(f"{where} needs start, stop and num, missing {', '.join(missing)}")
        num = value["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 0:
            raise ConfigError(f"{where}.num must be an integer >= 0, got {num!r}")
        check_point_count(num, f"{where}.num")
        lo, hi = _float(value["start"], f"{where}.start"), _float(value["stop"], f"{where}.stop")
        if not math.isfinite(hi - lo):
            raise ConfigError(f"{where} needs a finite stop - start, got start={lo}, stop={hi}")
        # 12 significant digits: 0.8, not linspace's 0.7999999999999999, in the table
        return tuple(float(f"{x:.12g}") for x in np.linspace(lo, hi, num))
    values = _typed(value, list, where)
    return tuple(_scalar(v, f"{where}[{i}]") for i, v in enumerate(values))


def _distribution(value: Any, where: str) -> Distribution:
    table = dict(_typed(value, dict, where))
    if "distribution" not in table:
        raise ConfigError(f"{where} needs distribution = one of {', '.join(DISTRIBUTIONS)}")
    kind = _typed(table.pop("distribution"), str, f"{where}.distribution")
    if kind not in DISTRIBUTIONS:
        raise ConfigError(
            f"{where}.distribution: {unknown_name('distribution', kind, DISTRIBUTIONS)}"
        )
    check_keys(table, DISTRIBUTIONS[kind][0], f"{where}.")
    try:
        return Distribution(kind, {k: _float(v, f"{where}.{k}") for k, v in table.items()})
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _arm(value: Any, base_dir: Path) -> SoftArm:
    if isinstance(value, str):
        if value == "paper":
            return PAPER_ARM
        return load_arm(base_dir / value)
    if isinstance(value, dict):
        try:
            return arm_from_mapping(value)
        except ConfigError as exc:
            raise ConfigError(f"study.arm: {exc}") from exc
    raise ConfigError(
        f'study.arm must be "paper", a path to an arm TOML file or an inline table, got {value!r}'
    )
