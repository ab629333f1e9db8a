"""Parameter sweeps and Monte Carlo studies of closed-loop runs, on Dask.

A :class:`Study` is a base scenario (arm, reference, controllers, simulated time) plus
axes: a grid over named parameters (:data:`PARAMETERS`) and/or Monte Carlo draws from
stated distributions with a seed. Every point builds the plant (mismatched against the
controllers' nominal model when a ``plant.*`` scale is not 1), runs
:func:`softmpc.simulate` and returns one row: the point's parameters, the metrics of
:func:`softmpc.compute_metrics`, a status (``"ok"`` or ``"failed"``) and the error.

Points run as ``dask.distributed`` tasks, on a :class:`distributed.LocalCluster` started
for the sweep (workers bound to 127.0.0.1, no dashboard) or on an existing scheduler. Each
finished row is appended to a JSON-lines journal at once, so an interrupted study loses
nothing and ``resume=True`` runs only the missing points. A point's random draws depend
only on (study seed, Monte Carlo sample index, parameter name), never on scheduling, so a
study gives the same table serially or on any number of workers.

The study file format is documented in docs/sweeps.md; :func:`load_study` reads it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import functools
import hashlib
import itertools
import json
import math
import os
import signal
import sys
import time
import warnings
import zlib
from collections.abc import Callable, Generator, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from softmpc._atomic import staged_file
from softmpc._validation import non_negative, positive
from softmpc.controllers.computed_torque import ComputedTorque
from softmpc.controllers.constrained_mpc import ConstrainedMPC
from softmpc.controllers.integral_mpc import DEFAULT_KI, IntegralMPC
from softmpc.errors import (
    ConfigError,
    MissingDependencyError,
    OutputExistsError,
    SoftMPCError,
)
from softmpc.io.arm_file import _check_keys, arm_from_mapping, load_arm
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.studies.comparison import CT_GAINS, TAU_LIMIT
from softmpc.studies.paper import CONTROLLERS as PAPER_CONTROLLERS
from softmpc.studies.paper import SCENARIOS, ControllerSpec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from softmpc.controllers.base import Controller
    from softmpc.model.dynamics import CurvatureDynamics

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_FAMILIES",
    "DISTRIBUTIONS",
    "PARAMETERS",
    "Distribution",
    "Study",
    "StudyPoint",
    "SweepOutcome",
    "SweepParameter",
    "benchmark_throughput",
    "iter_rows",
    "load_study",
    "plot_distributions",
    "plot_heatmap",
    "read_journal",
    "run_point",
    "run_study",
    "study_from_mapping",
    "summarize",
    "summary_markdown",
    "write_table",
]

JOURNAL_NAME = "journal.jsonl"
"""File name of the journal (one JSON object per finished point) in the output folder."""

STATUS_OK = "ok"
STATUS_FAILED = "failed"

# ---- the parameter registry -------------------------------------------------------------


def _set(settings: dict[str, Any], key: str, value: float) -> None:
    settings[key] = value


def _uniform_weight(settings: dict[str, Any], key: str, value: float) -> None:
    # One weight per horizon step (Ψ_q: prediction horizon p, Ψ_τ: control horizon m).
    steps = int(settings["horizon" if key == "psi_q" else "control_horizon"])
    settings[key] = (value,) * steps


def _scale_weight(settings: dict[str, Any], key: str, value: float) -> None:
    weights = key.removesuffix("_scale")
    settings[weights] = tuple((np.asarray(settings[weights], dtype=float) * value).tolist())


@dataclass(frozen=True)
class SweepParameter:
    """A scalar a study can sweep or draw.

    Attributes:
        name: dotted name, ``<target>.<key>`` (``plant.mass_scale``).
        target: what it changes: ``"plant"``, ``"sim"``, or a controller family
            (``"mpc"``, ``"pid"``; see :data:`CONTROLLER_FAMILIES`) whose settings it sets.
        key: the setting it changes within the target.
        description: one line, with the unit in brackets.
        check: validator ``(value, name) -> float`` from softmpc._validation.
        apply: ``(settings, key, value)``: how a controller parameter changes the
            controller's settings (default: ``settings[key] = value``).
    """

    name: str
    target: str
    key: str
    description: str
    check: Callable[[object, str], float] = positive
    apply: Callable[[dict[str, Any], str, float], None] = _set


def _parameter(
    name: str,
    description: str,
    check: Callable[[object, str], float] = positive,
    apply: Callable[[dict[str, Any], str, float], None] = _set,
) -> tuple[str, SweepParameter]:
    target, key = name.split(".", 1)
    return name, SweepParameter(name, target, key, description, check, apply)


PARAMETERS: dict[str, SweepParameter] = dict(
    [
        _parameter("plant.mass_scale", "factor on every segment mass (and inertia) of the plant"),
        _parameter("plant.stiffness_scale", "factor on every segment stiffness of the plant"),
        _parameter("plant.damping_scale", "factor on every segment damping of the plant"),
        _parameter(
            "mpc.psi_q",
            "tracking weight, the same on every prediction step [1/rad]",
            apply=_uniform_weight,
        ),
        _parameter(
            "mpc.psi_tau",
            "input weight, the same on every control step [1/(N·m)]",
            apply=_uniform_weight,
        ),
        _parameter(
            "mpc.psi_q_scale", "factor on the MPC's tracking weights Ψ_q", apply=_scale_weight
        ),
        _parameter(
            "mpc.psi_tau_scale", "factor on the MPC's input weights Ψ_τ", apply=_scale_weight
        ),
        _parameter("pid.kp", "proportional gain [N·m/rad]", non_negative),
        _parameter("pid.ki", "integral gain [N·m/(rad·s)]", non_negative),
        _parameter("pid.kd", "derivative gain [N·m·s/rad]", non_negative),
        _parameter("sim.physics_dt", "physics step of the plant integrator [s]"),
    ]
)
"""Every parameter a study may name, by dotted name; one line adds one. Controller
parameters are applied in this order (so ``mpc.psi_q`` comes before ``mpc.psi_q_scale``)."""

# ---- controllers ------------------------------------------------------------------------


def _model_based(
    cls: Callable[..., Controller], dyn: CurvatureDynamics, control_dt: float, **settings: Any
) -> Controller:
    return cls(dyn, dt=control_dt, **settings)


CONTROLLERS: dict[str, ControllerSpec] = {
    **PAPER_CONTROLLERS,
    "constrained_mpc": ControllerSpec(
        "ConstrainedMPC",
        {**PAPER_CONTROLLERS["mpc"].settings, "tau_min": -TAU_LIMIT, "tau_max": TAU_LIMIT},
        functools.partial(_model_based, ConstrainedMPC),
    ),
    "integral_mpc": ControllerSpec(
        "IntegralMPC",
        {**PAPER_CONTROLLERS["mpc"].settings, "ki": DEFAULT_KI},
        functools.partial(_model_based, IntegralMPC),
    ),
    "computed_torque": ControllerSpec(
        "ComputedTorque", dict(CT_GAINS), functools.partial(_model_based, ComputedTorque)
    ),
}
"""Controllers a study may name: the paper's two (:data:`CONTROLLERS`,
with the paper's settings) and the beyond-the-paper ones with the settings of
:mod:`softmpc.studies.comparison` (ConstrainedMPC at ±``TAU_LIMIT`` N·m). One entry adds one;
every setting can be overridden per study in ``[controllers.<name>]``."""

CONTROLLER_FAMILIES: dict[str, str] = {
    "mpc": "mpc",
    "constrained_mpc": "mpc",
    "integral_mpc": "mpc",
    "pid": "pid",
}
"""Controller name -> the parameter family that applies to it: ``mpc.*`` parameters set
the settings of every controller of family ``mpc``. A controller not listed is its own
family (no sweepable parameters until :data:`PARAMETERS` has some for it)."""


def _controller_registry() -> Mapping[str, ControllerSpec]:
    return CONTROLLERS


def _family(controller: str) -> str:
    return CONTROLLER_FAMILIES.get(controller, controller)


# ---- distributions ----------------------------------------------------------------------


def _draw_truncnormal(rng: np.random.Generator, p: Mapping[str, float]) -> float:
    # Rejection sampling: deterministic given the generator, and exact.
    for _ in range(10_000):
        x = rng.normal(p["mean"], p["std"])
        if p["low"] <= x <= p["high"]:
            return float(x)
    raise ConfigError(
        f"truncnormal(mean={p['mean']}, std={p['std']}, low={p['low']}, high={p['high']}) "
        "rejected 10000 draws; widen [low, high]"
    )


DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], Callable[[np.random.Generator, Any], float]]] = {
    "uniform": (("low", "high"), lambda rng, p: float(rng.uniform(p["low"], p["high"]))),
    "loguniform": (
        ("low", "high"),
        lambda rng, p: float(np.exp(rng.uniform(np.log(p["low"]), np.log(p["high"])))),
    ),
    "normal": (("mean", "std"), lambda rng, p: float(rng.normal(p["mean"], p["std"]))),
    "lognormal": (("mean", "sigma"), lambda rng, p: float(rng.lognormal(p["mean"], p["sigma"]))),
    "truncnormal": (("mean", "std", "low", "high"), _draw_truncnormal),
}
"""Distribution name -> (parameter names, draw function). ``lognormal`` takes the mean and
sigma of the underlying normal (numpy's convention): the median is exp(mean)."""


@dataclass(frozen=True)
class Distribution:
    """A distribution a Monte Carlo parameter is drawn from.

    Attributes:
        kind: a key of :data:`DISTRIBUTIONS`.
        params: its parameters by name (``{"low": 0.7, "high": 1.3}``).
    """

    kind: str
    params: Mapping[str, float]

    def __post_init__(self) -> None:
        if self.kind not in DISTRIBUTIONS:
            raise ConfigError(_unknown("distribution", self.kind, DISTRIBUTIONS))
        names, _ = DISTRIBUTIONS[self.kind]
        given = set(self.params)
        if given != set(names):
            raise ConfigError(
                f"{self.kind} takes parameters {', '.join(names)}, got {', '.join(sorted(given))}"
            )
        p = {k: float(v) for k, v in self.params.items()}
        if ("std" in p and p["std"] < 0) or ("sigma" in p and p["sigma"] < 0):
            raise ConfigError(f"{self.kind} spread must be >= 0, got {p}")
        if "low" in p and not p["low"] < p["high"]:
            raise ConfigError(f"{self.kind} needs low < high, got low={p['low']}, high={p['high']}")
        if self.kind == "loguniform" and p["low"] <= 0:
            raise ConfigError(f"loguniform needs low > 0, got low={p['low']}")
        object.__setattr__(self, "params", p)

    def draw(self, rng: np.random.Generator) -> float:
        """One draw from ``rng``."""
        return DISTRIBUTIONS[self.kind][1](rng, self.params)

    def describe(self) -> str:
        """``uniform(low=0.7, high=1.3)``."""
        args = ", ".join(f"{k}={v:g}" for k, v in self.params.items())
        return f"{self.kind}({args})"


# ---- the study --------------------------------------------------------------------------


def _scenario_registry() -> Mapping[str, Any]:
    return SCENARIOS


@dataclass(frozen=True)
class StudyPoint:
    """One simulation of a study.

    Attributes:
        index: position in the study's table (0-based); rows are sorted by it.
        controller: a key of :data:`CONTROLLERS`.
        sample: Monte Carlo sample index, or None for a pure grid.
        values: the swept and drawn parameter values, by name, in column order.
    """

    index: int
    controller: str
    sample: int | None
    values: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class Study:
    """A sweep: base scenario, grid axes and Monte Carlo distributions.

    Attributes:
        name: the study's name (titles, summary).
        arm: the nominal arm; the controllers' model is built from it.
        scenario: reference trajectory, a key of :data:`softmpc.studies.paper.SCENARIOS`
            (``ramp``: eq. (50), ``sine``: eq. (52)).
        controllers: controller names (keys of :data:`CONTROLLERS`),
            compared point by point on the same plants.
        t_final: simulated time per point [s].
        control_dt: control period [s].
        physics_dt: physics step [s], or None for simulate's default.
        seed: seed of the Monte Carlo draws.
        controller_settings: per controller, settings overriding its defaults.
        fixed: parameters set on every point, by name.
        grid: axes as (parameter name, values); the grid is their Cartesian product.
        samples: number of Monte Carlo samples (0: no Monte Carlo).
        distributions: Monte Carlo parameters as (name, distribution).
        heatmap_metric: metric shown in the heatmap, or None for the first metric.
    """

    name: str = "study"
    arm: SoftArm = PAPER_ARM
    scenario: str = "ramp"
    controllers: tuple[str, ...] = ("mpc", "pid")
    t_final: float = 3.0
    control_dt: float = 1e-3
    physics_dt: float | None = None
    seed: int = 0
    controller_settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    fixed: Mapping[str, float] = field(default_factory=dict)
    grid: tuple[tuple[str, tuple[float, ...]], ...] = ()
    samples: int = 0
    distributions: tuple[tuple[str, Distribution], ...] = ()
    heatmap_metric: str | None = None

    def __post_init__(self) -> None:
        if self.scenario not in _scenario_registry():
            raise ConfigError(_unknown("scenario", self.scenario, _scenario_registry()))
        if not self.controllers:
            raise ConfigError(
                "controllers is empty: name at least one of " + _names(_controller_registry())
            )
        for name in self.controllers:
            if name not in _controller_registry():
                raise ConfigError(_unknown("controller", name, _controller_registry()))
        if len(set(self.controllers)) != len(self.controllers):
            raise ConfigError(f"controllers lists a name twice: {list(self.controllers)}")
        for name in self.controller_settings:
            if name not in self.controllers:
                raise ConfigError(f"controllers.{name} is set but '{name}' is not in controllers")
        for key in ("t_final", "control_dt", "physics_dt"):
            value = getattr(self, key)
            if value is not None:
                try:
                    positive(value, f"study.{key}", "s")
                except SoftMPCError as exc:
                    raise ConfigError(str(exc)) from exc
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {self.seed!r}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 0:
            raise ConfigError(f"monte_carlo.samples must be an integer >= 0, got {self.samples!r}")
        if bool(self.samples) != bool(self.distributions):
            raise ConfigError(
                "monte_carlo needs both samples >= 1 and at least one distribution, got "
                f"samples={self.samples} and {len(self.distributions)} distributions"
            )
        names = [n for n, _ in self.grid] + [n for n, _ in self.distributions] + list(self.fixed)
        for n in names:
            _check_parameter(n, self.controllers)
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ConfigError(
                f"parameter {dup[0]} is given more than once (grid/monte_carlo/fixed)"
            )
        for n, values in self.grid:
            if not values:
                raise ConfigError(f"grid.{n} is empty: an axis needs at least one value")
            for v in values:
                _check_value(n, v, f"grid.{n}")
        for n, v in self.fixed.items():
            _check_value(n, v, f"fixed.{n}")

    # ---- points ---------------------------------------------------------------------

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Columns of swept and drawn parameters: grid axes, then Monte Carlo ones."""
        return tuple(n for n, _ in self.grid) + tuple(n for n, _ in self.distributions)

    @property
    def n_points(self) -> int:
        """Number of simulations: controllers x grid cells x Monte Carlo samples."""
        cells = math.prod(len(v) for _, v in self.grid)
        return cells * max(self.samples, 1) * len(self.controllers)

    def draws(self, sample: int) -> dict[str, float]:
        """The Monte Carlo values of one sample.

        Each parameter's draw comes from its own stream, seeded by (seed, sample, a CRC of
        the parameter's name): independent of scheduling, of the other parameters and of
        their order in the file.
        """
        out = {}
        for name, dist in self.distributions:
            seq = np.random.SeedSequence(self.seed, spawn_key=(sample, zlib.crc32(name.encode())))
            out[name] = dist.draw(np.random.default_rng(seq))
        return out

    def points(self) -> list[StudyPoint]:
        """Every point, by index: grid cells (row-major, axes in file order), then samples,
        then controllers innermost, so the controllers of one plant are adjacent."""
        cells = list(itertools.product(*(values for _, values in self.grid)))
        samples: list[int | None] = list(range(self.samples)) if self.samples else [None]
        grid_names = [n for n, _ in self.grid]
        pts: list[StudyPoint] = []
        for cell in cells:
            for sample in samples:
                values = dict(zip(grid_names, cell, strict=True))
                if sample is not None:
                    values.update(self.draws(sample))
                items = tuple((n, float(values[n])) for n in self.parameter_names)
                for ctrl in self.controllers:
                    pts.append(StudyPoint(len(pts), ctrl, sample, items))
        return pts

    def fingerprint(self) -> str:
        """SHA-256 of everything that determines the table (not output options)."""
        data = {
            "arm": dataclasses.asdict(self.arm),
            "scenario": self.scenario,
            "controllers": list(self.controllers),
            "t_final": self.t_final,
            "control_dt": self.control_dt,
            "physics_dt": self.physics_dt,
            "seed": self.seed,
            "controller_settings": {  # the effective settings, registry defaults included
                c: {**_controller_registry()[c].settings, **self.controller_settings.get(c, {})}
                for c in self.controllers
            },
            "fixed": dict(self.fixed),
            "grid": [[n, list(v)] for n, v in self.grid],
            "samples": self.samples,
            "distributions": [[n, d.kind, dict(d.params)] for n, d in self.distributions],
        }
        text = json.dumps(data, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()

    def check_buildable(self) -> None:
        """Build every controller once with its base settings (fails early, with the name).

        Raises:
            ConfigError: a controller rejects its settings.
        """
        from softmpc.model.dynamics import CurvatureDynamics

        dyn = CurvatureDynamics(self.arm)
        for ctrl in self.controllers:
            try:
                _controller_for(self, ctrl, {}, dyn)
            except SoftMPCError as exc:
                raise ConfigError(f"controllers.{ctrl}: {exc}") from exc
            except (TypeError, KeyError) as exc:
                raise ConfigError(f"controllers.{ctrl}: bad settings: {exc}") from exc


def _names(options: Iterable[str]) -> str:
    return ", ".join(sorted(options))


def _unknown(what: str, name: object, options: Iterable[str]) -> str:
    options = list(options)
    close = difflib.get_close_matches(str(name), options, n=3)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return f"unknown {what} {name!r}{hint} (known: {_names(options)})"


def _check_parameter(name: str, controllers: Sequence[str]) -> None:
    if name not in PARAMETERS:
        raise ConfigError(_unknown("parameter", name, PARAMETERS))
    target = PARAMETERS[name].target
    families = {_family(c) for c in controllers}
    if target not in ("plant", "sim") and target not in families:
        raise ConfigError(
            f"parameter {name} applies to '{target}' controllers, but the study runs "
            f"{list(controllers)}"
        )


def _check_value(name: str, value: object, where: str) -> float:
    try:
        return PARAMETERS[name].check(value, where)
    except SoftMPCError as exc:
        raise ConfigError(str(exc)) from exc


# ---- reading study files ----------------------------------------------------------------

_STUDY_KEYS = (
    "name",
    "arm",
    "scenario",
    "controllers",
    "t_final",
    "control_dt",
    "physics_dt",
    "seed",
)
_TOP_KEYS = ("study", "controllers", "fixed", "grid", "monte_carlo", "output")


def load_study(path: str | PathLike[str]) -> Study:
    """Read a study from a TOML file (format in docs/sweeps.md).

    Args:
        path: the study file; an ``arm`` file named in it is relative to the study file.

    Returns:
        The validated study (its controllers have been built once).

    Raises:
        ConfigError: the file is missing or malformed; the message starts with the file
            name and names the field (unknown keys and parameters with close matches).
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: study file not found") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read study file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc
    try:
        study = study_from_mapping(data, base_dir=p.parent)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc
    return study


def study_from_mapping(data: Mapping[str, Any], base_dir: str | PathLike[str] = ".") -> Study:
    """Build a :class:`Study` from a mapping with the layout of the study file.

    Raises:
        ConfigError: as :func:`load_study`.
    """
    _check_keys(data, _TOP_KEYS, "")
    head = _table(data, "study")
    _check_keys(head, _STUDY_KEYS, "study.")
    kwargs: dict[str, Any] = {}
    for key in ("name", "scenario"):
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
    if "arm" in head:
        kwargs["arm"] = _arm(head["arm"], Path(base_dir))

    settings = _table(data, "controllers")
    kwargs["controller_settings"] = {}
    for ctrl, table in settings.items():
        registry = _controller_registry()
        if ctrl not in registry:
            raise ConfigError(f"[controllers.{ctrl}]: {_unknown('controller', ctrl, registry)}")
        table = _typed(table, dict, f"controllers.{ctrl}")
        _check_keys(table, tuple(registry[ctrl].settings), f"controllers.{ctrl}.")
        kwargs["controller_settings"][ctrl] = dict(table)

    kwargs["fixed"] = {n: _float(v, f"fixed.{n}") for n, v in _table(data, "fixed").items()}
    kwargs["grid"] = tuple((n, _axis(v, f"grid.{n}")) for n, v in _table(data, "grid").items())

    mc = _table(data, "monte_carlo")
    _check_keys(mc, ("samples", "parameters"), "monte_carlo.")
    if mc:
        kwargs["samples"] = mc.get("samples", 0)
        params = _typed(mc.get("parameters", {}), dict, "monte_carlo.parameters")
        kwargs["distributions"] = tuple(
            (n, _distribution(v, f"monte_carlo.parameters.{n}")) for n, v in params.items()
        )

    out = _table(data, "output")
    _check_keys(out, ("heatmap_metric",), "output.")
    if "heatmap_metric" in out:
        kwargs["heatmap_metric"] = _typed(out["heatmap_metric"], str, "output.heatmap_metric")

    # Parameter names first: their errors are the most useful ones to see.
    for n, _ in kwargs["grid"]:
        if n not in PARAMETERS:
            raise ConfigError(f"grid: {_unknown('parameter', n, PARAMETERS)}")
    for n, _ in kwargs.get("distributions", ()):
        if n not in PARAMETERS:
            raise ConfigError(f"monte_carlo.parameters: {_unknown('parameter', n, PARAMETERS)}")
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
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            f"{where} must be a number (SI units), got {type(value).__name__} {value!r}"
        )
    return float(value)


def _axis(value: Any, where: str) -> tuple[float, ...]:
    """An axis: a list of numbers or ``{start, stop, num}`` (inclusive linspace)."""
    if isinstance(value, dict):
        _check_keys(value, ("start", "stop", "num"), f"{where}.")
        missing = [k for k in ("start", "stop", "num") if k not in value]
        if missing:
            raise ConfigError(f"{where} needs start, stop and num, missing {', '.join(missing)}")
        num = value["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 0:
            raise ConfigError(f"{where}.num must be an integer >= 0, got {num!r}")
        lo, hi = _float(value["start"], f"{where}.start"), _float(value["stop"], f"{where}.stop")
        # 12 significant digits: 0.8, not linspace's 0.7999999999999999, in the table
        return tuple(float(f"{x:.12g}") for x in np.linspace(lo, hi, num))
    values = _typed(value, list, where)
    return tuple(_float(v, f"{where}[{i}]") for i, v in enumerate(values))


def _distribution(value: Any, where: str) -> Distribution:
    table = dict(_typed(value, dict, where))
    if "distribution" not in table:
        raise ConfigError(f"{where} needs distribution = one of {_names(DISTRIBUTIONS)}")
    kind = _typed(table.pop("distribution"), str, f"{where}.distribution")
    if kind not in DISTRIBUTIONS:
        raise ConfigError(f"{where}.distribution: {_unknown('distribution', kind, DISTRIBUTIONS)}")
    _check_keys(table, DISTRIBUTIONS[kind][0], f"{where}.")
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


# ---- one point --------------------------------------------------------------------------


def _controller_for(
    study: Study, ctrl: str, values: Mapping[str, float], dyn: CurvatureDynamics
) -> Controller:
    """The controller ``ctrl`` on the nominal model ``dyn``: the registry's settings, then
    the study's ``[controllers.<name>]``, then this point's parameters of its family."""
    spec = _controller_registry()[ctrl]
    settings = dict(spec.settings)
    settings.update(study.controller_settings.get(ctrl, {}))
    family = _family(ctrl)
    for param in PARAMETERS.values():
        if param.target == family and param.name in values:
            param.apply(settings, param.key, values[param.name])
    return spec.build(dyn, study.control_dt, **settings)


def run_point(study: Study, point: StudyPoint) -> dict[str, Any]:
    """Simulate one point and return its row (this is the Dask task).

    A failure of the simulation or of the controller is recorded in the row (status
    ``"failed"``, ``error`` = ``"<ExceptionType>: <message>"``), never raised, so one point
    cannot stop a study. Warnings are recorded in ``warning`` the same way in every
    process, so serial and distributed runs give the same rows.

    Returns:
        ``{"index", "controller", ["sample"], <parameters>, "status", "error", "warning",
        <metrics>}``; metrics are floats, or None for a failed point.
    """
    from softmpc.analysis.metrics import compute_metrics
    from softmpc.model.dynamics import CurvatureDynamics
    from softmpc.sim.loop import simulate

    row: dict[str, Any] = {"index": point.index, "controller": point.controller}
    if point.sample is not None:
        row["sample"] = point.sample
    values = dict(point.values)
    row.update(values)
    values = {**study.fixed, **values}
    metrics: dict[str, float | None] = {}
    error = ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            scale = {
                key: values.get(f"plant.{key}_scale", 1.0)
                for key in ("mass", "stiffness", "damping")
            }
            nominal = CurvatureDynamics(study.arm)
            plant = (
                nominal
                if set(scale.values()) == {1.0}
                else CurvatureDynamics(study.arm.scaled(**scale))
            )
            controller = _controller_for(study, point.controller, values, nominal)
            result = simulate(
                plant,
                controller,
                _scenario_registry()[study.scenario].reference,
                t_final=study.t_final,
                control_dt=study.control_dt,
                physics_dt=values.get("sim.physics_dt", study.physics_dt),
            )
            metrics = _flatten_metrics(compute_metrics(result))
        except Exception as exc:  # recorded in the row: a failing point must not stop a study
            error = f"{type(exc).__name__}: {exc}"
    row["status"] = STATUS_FAILED if error else STATUS_OK
    row["error"] = error
    row["warning"] = "; ".join(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    row.update(metrics)
    return row


SWEEP_METRICS = (
    "tip_error_final_mm",
    "curvature_error_final_rad",
    "curvature_error_rms_rad",
    "curvature_error_rms_per_segment_rad",
    "tau_max_abs",
    "overshoot_percent",
    "settling_time_s",
)
"""The entries of :func:`softmpc.compute_metrics` a sweep records, in column order. Its
settings (``t_final_s``, ``settle_band``, ...) are not results, and its controller wall
times are left out on purpose: they differ from run to run, and a sweep's table must not."""

_VECTOR_LABELS = {"tip_error_final_mm": ("x", "y")}
"""Suffixes of vector metrics that are not per segment (those get _1, _2, ...)."""


def _flatten_metrics(metrics: Mapping[str, Any]) -> dict[str, float | None]:
    """The :data:`SWEEP_METRICS` as columns: scalars stay, vectors become ``name_1``,
    ``name_2``, ... (``_x``, ``_y`` for the tip). None (e.g. a segment that never settled)
    stays None; a non-finite value is an error (a row never holds a silent NaN)."""
    out: dict[str, float | None] = {}
    for name in SWEEP_METRICS:
        value = metrics[name]
        if isinstance(value, (list, tuple, np.ndarray)):
            labels = _VECTOR_LABELS.get(name, tuple(str(i + 1) for i in range(len(value))))
            items = {f"{name}_{label}": v for label, v in zip(labels, value, strict=True)}
        else:
            items = {name: value}
        for key, v in items.items():
            if v is not None and not math.isfinite(v):
                raise SoftMPCError(f"metric {key} is not finite: {v}")
            out[key] = None if v is None else float(v)
    return out


# ---- running points ---------------------------------------------------------------------


def local_cluster(n_workers: int) -> Any:
    """A LocalCluster of single-threaded worker processes listening on 127.0.0.1 only.

    Every server of the cluster binds to 127.0.0.1: the scheduler, the workers and the
    scheduler's HTTP endpoint, which Dask starts even without a dashboard; it gets a free
    port (``127.0.0.1:0``) because Dask's default 8787 warns and moves when taken.
    """
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": False},
    )


def iter_rows(
    study: Study,
    points: Sequence[StudyPoint],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
) -> Generator[dict[str, Any], None, None]:
    """Run ``points`` and yield their rows as they finish (any order).

    Args:
        study: the study.
        points: the points to run.
        workers: 0 runs serially in this process; N >= 1 starts a LocalCluster of N
            single-threaded worker processes on 127.0.0.1 (no dashboard); None uses one
            worker per CPU core. Ignored with ``scheduler``.
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``); its
            workers must have softmpc installed.

    The local cluster is shut down when the iterator ends, is closed, or raises (also on
    KeyboardInterrupt); close it with ``contextlib.closing`` if you stop early.

    Raises:
        SoftMPCError: a Dask worker was lost (finished rows are already yielded).
    """
    if not points:
        return
    if scheduler is None and workers == 0:
        for point in points:
            yield run_point(study, point)
        return
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a runtime dependency
        raise MissingDependencyError(
            "sweeps need dask.distributed: pip install 'dask[distributed]'"
        ) from exc
    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            client = stack.enter_context(Client(scheduler))
        else:
            n = workers if workers is not None else _cores()
            if n < 0:
                raise SoftMPCError(f"workers must be >= 0, got {n}")
            cluster = stack.enter_context(local_cluster(n))
            client = stack.enter_context(Client(cluster))
            client.run(_ignore_interrupts)
        futures = [client.submit(run_point, study, p, pure=False) for p in points]
        try:
            for future in as_completed(futures):
                try:
                    row = future.result()
                except Exception as exc:  # a lost worker or scheduler, not a point's failure
                    raise SoftMPCError(
                        f"a Dask task failed outside the simulation ({type(exc).__name__}: "
                        f"{exc}); finished points are kept, rerun with resume"
                    ) from exc
                future.release()
                yield row
        finally:
            client.cancel(futures)


def _cores() -> int:
    """CPU cores this process may run on (the affinity mask, where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def _ignore_interrupts() -> None:
    """Run on each worker of a local cluster: Ctrl-C reaches the whole process group, but
    only the sweep's own process should act on it (it then shuts the cluster down in
    order); a worker interrupted mid-task would print a traceback and die instead."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# ---- the journal ------------------------------------------------------------------------


def read_journal(path: str | PathLike[str], study: Study) -> dict[int, dict[str, Any]]:
    """Rows recorded in a journal, by point index.

    A trailing partial line (the process was killed while writing) is ignored.

    Raises:
        ConfigError: the journal was written for a different study.
    """
    p = Path(path)
    rows: dict[int, dict[str, Any]] = {}
    with p.open(encoding="utf-8") as fh:
        lines = fh.read().split("\n")
    header, *body = lines
    try:
        fingerprint = json.loads(header)["study"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{p}: not a sweep journal (bad first line)") from exc
    if fingerprint != study.fingerprint():
        raise ConfigError(
            f"{p} was written by a different study (fingerprint {fingerprint[:12]}, this "
            f"study {study.fingerprint()[:12]}); use another --out or start over with --force"
        )
    for line in body:
        if not line:
            continue
        try:
            row = json.loads(line)
        except ValueError:
            continue  # only the last line can be partial: it was not flushed in full
        rows.setdefault(int(row["index"]), row)
    return rows


def _open_journal(
    path: Path, study: Study, resume: bool, force: bool
) -> tuple[TextIO, dict[int, dict[str, Any]]]:
    """Open the journal for appending; return (file, rows already there)."""
    if path.exists() and resume:
        done = read_journal(path, study)
        with path.open("rb+") as raw:  # drop a partial last line before appending
            raw.truncate(raw.read().rfind(b"\n") + 1)
        return path.open("a", encoding="utf-8"), done
    if path.exists() and not force:
        raise OutputExistsError(
            f"{path} exists: pass --resume to continue that sweep or --force to start over"
        )
    fh = path.open("w", encoding="utf-8")
    header = {"study": study.fingerprint(), "name": study.name, "n_points": study.n_points}
    fh.write(json.dumps(header) + "\n")
    fh.flush()
    return fh, {}


# ---- the whole study --------------------------------------------------------------------


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_study` did.

    Attributes:
        rows: every row of the table, sorted by index.
        files: the files written, by kind (``table_csv``, ``summary_md``, ``heatmap``, ...).
        n_run: points simulated in this call (the rest came from the journal).
        n_failed: rows with status ``"failed"``.
        elapsed: wall time of the simulations of this call [s].
    """

    rows: list[dict[str, Any]]
    files: dict[str, Path]
    n_run: int
    n_failed: int
    elapsed: float


def run_study(
    study: Study,
    out_dir: str | PathLike[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    force: bool = False,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> SweepOutcome:
    """Run a study, journal every row as it finishes, and write the table, summary, figures.

    Args:
        study: the study.
        out_dir: output folder (created); the journal is ``out_dir/journal.jsonl``.
        workers, scheduler: as :func:`iter_rows`.
        resume: continue the journal in ``out_dir``, running only missing points.
        force: start over even if a journal exists.
        on_row: called with each new row as it finishes (e.g. a progress bar).
        on_start: called once with (points to run, total points).

    Returns:
        The outcome; its rows equal those of an uninterrupted run.

    Raises:
        OutputExistsError: a journal exists and neither resume nor force was given.
        ConfigError: resume with a journal of a different study.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fh, done = _open_journal(out / JOURNAL_NAME, study, resume, force)
    todo = [p for p in study.points() if p.index not in done]
    if on_start is not None:
        on_start(len(todo), study.n_points)
    start = time.perf_counter()
    with (
        fh,
        contextlib.closing(iter_rows(study, todo, workers=workers, scheduler=scheduler)) as rows,
    ):
        for row in rows:
            fh.write(json.dumps(row, allow_nan=False) + "\n")
            fh.flush()
            done[row["index"]] = row
            if on_row is not None:
                on_row(row)
    elapsed = time.perf_counter() - start
    table = [done[i] for i in sorted(done)]
    files = write_outputs(study, table, out)
    n_failed = sum(r["status"] == STATUS_FAILED for r in table)
    return SweepOutcome(table, files, len(todo), n_failed, elapsed)


# ---- table, summary, figures ------------------------------------------------------------


def _columns(study: Study, rows: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[str]]:
    """(all columns in order, metric columns)."""
    head = ["index", "controller"] + (["sample"] if study.samples else [])
    head += [*study.parameter_names, "status", "error", "warning"]
    metrics: list[str] = []
    for row in rows:
        for key in row:
            if key not in head and key not in metrics:
                metrics.append(key)
    return head + metrics, metrics


def write_table(
    study: Study, rows: Sequence[Mapping[str, Any]], out_dir: str | PathLike[str]
) -> dict[str, Path]:
    """Write the table as ``table.csv`` (floats in full precision) and ``table.parquet``."""
    import csv

    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out_dir)
    columns, _ = _columns(study, rows)
    csv_path, pq_path = out / "table.csv", out / "table.parquet"
    with staged_file(csv_path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_csv_cell(row.get(c)) for c in columns])
    types = {
        "index": pa.int64(),
        "sample": pa.int64(),
        "controller": pa.string(),
        "status": pa.string(),
        "error": pa.string(),
        "warning": pa.string(),
    }
    schema = pa.schema([(c, types.get(c, pa.float64())) for c in columns])
    table = pa.Table.from_pylist([{c: row.get(c) for c in columns} for row in rows], schema=schema)
    with staged_file(pq_path) as tmp:
        pq.write_table(table, tmp)
    return {"table_csv": csv_path, "table_parquet": pq_path}


def _csv_cell(value: Any) -> Any:
    """Empty for a missing metric; floats in full precision (repr round-trips exactly)."""
    if value is None:
        return ""
    return repr(value) if isinstance(value, float) else value


def summarize(study: Study, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Worst case and quantiles of each metric, per controller.

    The worst case is the largest value (every metric of softmpc.analysis.metrics is an error or an
    effort: larger is worse); it comes with the index and parameters of that point.
    Quantiles are over the successful points where the metric is defined;
    ``n_undefined`` counts the others (e.g. a settling time of a run that never settled,
    which is worse than any defined one).

    Returns:
        ``{"study", "n_points", "controllers": {name: {"n_ok", "n_failed", "failures":
        [first errors], "metrics": {metric: {"n_undefined", "min", "p50", "p90", "p95",
        "max", "mean", "worst_index", "worst_parameters"}}}}}``.
    """
    _, metric_names = _columns(study, rows)
    summary: dict[str, Any] = {"study": study.name, "n_points": len(rows), "controllers": {}}
    for ctrl in study.controllers:
        mine = [r for r in rows if r["controller"] == ctrl]
        ok = [r for r in mine if r["status"] == STATUS_OK]
        failed = [r for r in mine if r["status"] == STATUS_FAILED]
        entry: dict[str, Any] = {
            "n_ok": len(ok),
            "n_failed": len(failed),
            "failures": [{"index": r["index"], "error": r["error"]} for r in failed[:5]],
            "metrics": {},
        }
        for m in metric_names:
            defined = [r for r in ok if r.get(m) is not None]
            vals = np.array([r[m] for r in defined], dtype=float)
            if vals.size == 0:
                continue
            worst = defined[int(np.argmax(vals))]
            entry["metrics"][m] = {
                "n_undefined": len(ok) - len(defined),
                "min": float(vals.min()),
                "p50": float(np.quantile(vals, 0.5)),
                "p90": float(np.quantile(vals, 0.9)),
                "p95": float(np.quantile(vals, 0.95)),
                "max": float(vals.max()),
                "mean": float(vals.mean()),
                "worst_index": int(worst["index"]),
                "worst_parameters": {n: worst[n] for n in study.parameter_names},
            }
        summary["controllers"][ctrl] = entry
    return summary


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """The summary as Markdown: one table per controller."""
    lines = [f"# Sweep summary: {summary['study']}", "", f"{summary['n_points']} points.", ""]
    for ctrl, entry in summary["controllers"].items():
        lines += [f"## {ctrl}: {entry['n_ok']} ok, {entry['n_failed']} failed", ""]
        for f in entry["failures"]:
            lines.append(f"- point {f['index']} failed: {f['error']}")
        if entry["failures"]:
            lines.append("")
        if not entry["metrics"]:
            continue
        lines += [
            "| metric | min | median | p90 | p95 | worst | worst at | undefined |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for m, s in entry["metrics"].items():
            where = ", ".join(f"{k}={v:.4g}" for k, v in s["worst_parameters"].items())
            cells = " | ".join(f"{s[k]:.4g}" for k in ("min", "p50", "p90", "p95", "max"))
            lines.append(f"| {m} | {cells} | #{s['worst_index']} {where} | {s['n_undefined']} |")
        lines.append("")
    return "\n".join(lines)


def _heatmap_metric(study: Study, rows: Sequence[Mapping[str, Any]]) -> str | None:
    _, metrics = _columns(study, rows)
    if study.heatmap_metric is not None:
        if study.heatmap_metric not in metrics and metrics:
            raise ConfigError(_unknown("output.heatmap_metric", study.heatmap_metric, metrics))
        return study.heatmap_metric
    if DEFAULT_HEATMAP_METRIC in metrics:
        return DEFAULT_HEATMAP_METRIC
    return metrics[0] if metrics else None


DEFAULT_HEATMAP_METRIC = "curvature_error_rms_rad"


def plot_heatmap(study: Study, rows: Sequence[Mapping[str, Any]], metric: str) -> Figure:
    """Heatmap of ``metric`` over a 2-D grid, one panel per controller, shared colour scale.

    With Monte Carlo samples per cell, a cell shows the worst (largest) value over its
    samples. Cells without a value (failed, or the metric undefined) are grey; failed
    points are marked with a red "x".

    Raises:
        ConfigError: the study's grid is not 2-D.
    """
    from matplotlib.figure import Figure

    if len(study.grid) != 2:
        raise ConfigError(f"a heatmap needs a 2-D grid, the study has {len(study.grid)} axes")
    (xname, xs), (yname, ys) = study.grid
    panels = {}
    for ctrl in study.controllers:
        z = np.full((len(ys), len(xs)), -np.inf)
        failed = np.zeros_like(z, dtype=bool)
        for r in rows:
            if r["controller"] != ctrl:
                continue
            i, j = ys.index(r[yname]), xs.index(r[xname])
            if r["status"] == STATUS_OK and r.get(metric) is not None:
                z[i, j] = max(z[i, j], r[metric])
            else:
                failed[i, j] = True
        z[np.isinf(z)] = np.nan  # cells with no successful run: drawn as missing, flagged below
        panels[ctrl] = (np.ma.masked_invalid(z), failed)
    finite = [p[0].compressed() for p in panels.values() if p[0].count()]
    vmin, vmax = (min(a.min() for a in finite), max(a.max() for a in finite)) if finite else (0, 1)
    fig = Figure(figsize=(4.2 * len(panels) + 1.0, 3.8), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    mesh = None
    for ax, (ctrl, (z, failed)) in zip(axes, panels.items(), strict=True):
        ax.set_facecolor("0.85")
        mesh = ax.pcolormesh(_edges(xs), _edges(ys), z, vmin=vmin, vmax=vmax, cmap="viridis")
        for i, j in zip(*np.nonzero(failed), strict=True):
            ax.plot(xs[j], ys[i], "x", color="red", markersize=8)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if not np.ma.is_masked(z[i, j]):
                    ax.text(
                        xs[j],
                        ys[i],
                        f"{z[i, j]:.3g}",
                        ha="center",
                        va="center",
                        fontsize=6,
                        color="w" if z[i, j] < (vmin + vmax) / 2 else "k",
                    )
        ax.set_xticks(xs)
        ax.set_yticks(ys)
        ax.set_title(ctrl)
        ax.set_xlabel(xname)
        ax.set_ylabel(yname)
    if mesh is not None:
        suffix = " (worst over samples)" if study.samples else ""
        fig.colorbar(mesh, ax=list(axes), label=metric + suffix)
    fig.suptitle(f"{study.name}: {metric}")
    return fig


def _edges(centres: Sequence[float]) -> np.ndarray:
    c = np.asarray(centres, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def plot_distributions(study: Study, rows: Sequence[Mapping[str, Any]]) -> Figure:
    """Histograms of every metric, the controllers overlaid (points where it is defined)."""
    from matplotlib.figure import Figure

    _, metrics = _columns(study, rows)
    ncols = min(3, max(len(metrics), 1))
    nrows = max(1, math.ceil(len(metrics) / ncols))
    fig = Figure(figsize=(4.0 * ncols, 3.0 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, m in zip(axes, metrics, strict=False):
        per_ctrl = {
            ctrl: [r[m] for r in rows if r["controller"] == ctrl and r.get(m) is not None]
            for ctrl in study.controllers
        }
        bins = _bins([v for vals in per_ctrl.values() for v in vals])
        for ctrl, vals in per_ctrl.items():
            if vals:
                ax.hist(vals, bins=bins, alpha=0.6, label=f"{ctrl} (n={len(vals)})")
        if bins.size > 1 and bins[0] > 0 and bins[-1] / bins[0] > 100:
            ax.set_xscale("log")
        ax.set_xlabel(m)
        ax.set_ylabel("points")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "undefined at every point", ha="center", transform=ax.transAxes)
    for ax in axes[len(metrics) :]:
        ax.set_visible(False)
    fig.suptitle(f"{study.name}: distributions over {max(study.samples, 1)} samples")
    return fig


def _bins(values: Sequence[float], n: int = 30) -> np.ndarray:
    """Bin edges shared by every controller: logarithmic when the positive values span
    more than two decades (heavy tails, e.g. a few unstable plants), linear otherwise."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return np.array([0.0, 1.0])
    lo, hi = float(v.min()), float(v.max())
    if lo > 0 and hi / lo > 100:
        return np.geomspace(lo, hi, n + 1)
    if hi == lo:
        half = 0.01 * abs(lo) or 0.5
        return np.array([lo - half, lo + half])
    return np.linspace(lo, hi, n + 1)


def write_outputs(
    study: Study, rows: Sequence[Mapping[str, Any]], out_dir: str | PathLike[str]
) -> dict[str, Path]:
    """Write table (CSV, Parquet), summary (JSON, Markdown) and figures into ``out_dir``."""
    from softmpc.analysis.plots import save_figure

    out = Path(out_dir)
    files = write_table(study, rows, out)
    summary = summarize(study, rows)
    texts = {
        "summary_json": ("summary.json", json.dumps(summary, indent=2) + "\n"),
        "summary_md": ("summary.md", summary_markdown(summary)),
    }
    for kind, (name, text) in texts.items():
        with staged_file(out / name) as tmp:
            tmp.write_text(text, encoding="utf-8")
        files[kind] = out / name
    metric = _heatmap_metric(study, rows)
    if len(study.grid) == 2 and metric is not None:
        files["heatmap"] = save_figure(plot_heatmap(study, rows, metric), out / "heatmap.png")
    if study.samples and metric is not None:
        files["distributions"] = save_figure(
            plot_distributions(study, rows), out / "distributions.png"
        )
    return files


# ---- benchmark --------------------------------------------------------------------------


def benchmark_throughput(
    n_points: int = 40,
    t_final: float = 0.1,
    workers: int = 2,
    repeats: int = 3,
    controller: str = "mpc",
) -> dict[str, Any]:
    """Sweep throughput [simulations/s], serial and on a local cluster.

    The sweep is ``n_points`` runs of the paper's ramp with the plant's stiffness scale
    spread over 0.8-1.2, run through :func:`iter_rows` exactly as ``softmpc sweep`` runs
    them (the cluster through its scheduler address, rows streamed with ``as_completed``).
    Cluster start-up (and the workers' first import of softmpc) is measured separately and
    excluded: the cluster is started and warmed up with one task per worker first (the
    serial mode is warmed up with one point too). The serial and cluster runs alternate,
    so a machine whose load changes affects both alike; each throughput is the median over
    ``repeats``. ``cluster_efficiency`` is, per cluster run, the workers' compute time
    (from Dask's task stream) over workers × wall time: the share of the run the workers
    were busy simulating, which a machine shared with other jobs does not distort. The CPU
    seconds per simulation (this process serially, all workers on the cluster) show
    whether the cluster does more work per point; on an idle machine the speed-up is then
    about ``workers x efficiency x serial CPU / cluster CPU``.

    Args:
        n_points: points of the sweep.
        t_final: simulated time per point [s].
        workers: worker processes of the LocalCluster.
        repeats: timed runs of each mode.
        controller: the controller of every point (a key of :data:`CONTROLLERS`).

    Returns:
        ``{"n_points", "t_final", "workers", "repeats", "serial_per_s", "cluster_per_s",
        "speedup", "cluster_startup_s", "serial_runs_s", "cluster_runs_s",
        "cluster_efficiency", "serial_cpu_per_simulation_s", "cluster_cpu_per_simulation_s"}``.

    Raises:
        SoftMPCError: a benchmark point failed.
    """
    from distributed import Client, get_task_stream, wait

    study = Study(
        name="throughput",
        controllers=(controller,),
        t_final=t_final,
        grid=(("plant.stiffness_scale", tuple(np.linspace(0.8, 1.2, n_points).tolist())),),
    )
    points = study.points()
    run_point(study, points[0])  # warm-up: imports, as the cluster's warm-up tasks do
    serial: list[float] = []
    cluster_runs: list[float] = []
    busy: list[float] = []  # seconds the workers spent computing, per cluster run
    serial_cpu: list[float] = []  # CPU seconds of this process, per serial run
    cluster_cpu: list[float] = []  # CPU seconds of all workers, per cluster run
    t0 = time.perf_counter()
    with (
        local_cluster(workers) as cluster,
        Client(cluster) as client,
    ):
        wait([client.submit(run_point, study, points[0], pure=False) for _ in range(workers)])
        startup = time.perf_counter() - t0
        for _ in range(repeats):
            cpu0, t0 = time.process_time(), time.perf_counter()
            rows = list(iter_rows(study, points, workers=0))
            serial.append(time.perf_counter() - t0)
            serial_cpu.append(time.process_time() - cpu0)
            _raise_on_failures(rows)
            cpu_before = client.run(time.process_time)
            with get_task_stream(client=client) as stream:
                t0 = time.perf_counter()
                rows = list(iter_rows(study, points, scheduler=cluster.scheduler_address))
                cluster_runs.append(time.perf_counter() - t0)
            cpu_after = client.run(time.process_time)
            cluster_cpu.append(sum(cpu_after[w] - cpu_before[w] for w in cpu_after))
            _raise_on_failures(rows)
            busy.append(
                sum(
                    ss["stop"] - ss["start"]
                    for task in stream.data
                    for ss in task["startstops"]
                    if ss["action"] == "compute"
                )
            )
    serial_rate = n_points / float(np.median(serial))
    cluster_rate = n_points / float(np.median(cluster_runs))
    return {
        "n_points": n_points,
        "t_final": t_final,
        "workers": workers,
        "repeats": repeats,
        "serial_per_s": serial_rate,
        "cluster_per_s": cluster_rate,
        "speedup": cluster_rate / serial_rate,
        "cluster_startup_s": startup,
        "serial_runs_s": serial,
        "cluster_runs_s": cluster_runs,
        "cluster_efficiency": [b / (workers * w) for b, w in zip(busy, cluster_runs, strict=True)],
        "serial_cpu_per_simulation_s": float(np.median(serial_cpu)) / n_points,
        "cluster_cpu_per_simulation_s": float(np.median(cluster_cpu)) / n_points,
    }


def _raise_on_failures(rows: Iterable[Mapping[str, Any]]) -> None:
    for r in rows:
        if r["status"] != STATUS_OK:
            raise SoftMPCError(f"benchmark point {r['index']} failed: {r['error']}")
