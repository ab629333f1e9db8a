"""The parameters a fit may adjust, and the map from the parameter vector θ to an arm.

A parameter is named ``NAME`` (one value per segment, or per input for ``offset``) or
``NAME:shared`` (one factor on every segment's value, or one offset for every input).
Positive quantities (stiffness, damping, mass, inertia, the actuator's gain, tau_up and
tau_down) are fitted as θ = ln(value) (a shared one as θ = ln(factor)), so they stay
positive and a step in θ is a relative change; the delay [s] (>= 0) and the input offset
are fitted as they are.

On an arm with :class:`~softmpc.Tendons`, ``tendon_gain`` is one positive factor per
tendon on its offsets (its effective moment arms: a guide that lets the cable sit closer to
the backbone than drawn, a cable that stretches), fitted as θ = ln(factor) from 1, and
``friction`` each tendon's capstan coefficient μ [-], fitted as it is within [0, 1] (its
start must be > 0: a tendon without friction has no friction state to fit);
``friction:shared`` is one μ for every tendon.

``relaxation`` is the segments' viscoelastic branches (docs/viscoelasticity.md): two
positive entries per branch, its stiffness (``relaxation_stiffness1``: segment 1's branch;
``relaxation_stiffness1_2``: its second branch) and its time constant
(``relaxation_time1``), for the branches the arm has, or one standard-linear-solid branch
per segment (:data:`RELAXATION_GUESS`) for an arm that has none.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from softmpc._validation import did_you_mean
from softmpc.errors import InvalidParameterError
from softmpc.model.actuators import PressureLag, Tendons
from softmpc.model.arm import Segment, SoftArm

__all__ = [
    "ACTUATOR_PARAMETERS",
    "PARAMETERS",
    "SEGMENT_PARAMETERS",
    "SPATIAL_PARAMETERS",
    "TENDON_PARAMETERS",
    "Parameter",
    "Parametrisation",
    "parametrise",
]

SEGMENT_PARAMETERS = ("stiffness", "damping", "mass", "inertia")
"""Segment fields a fit may adjust (length-independent ones)."""

SPATIAL_PARAMETERS = (
    "stiffness_y",
    "damping_y",
    "axial_stiffness",
    "axial_damping",
    "axial_inertia",
)
"""A spatial segment's own fields a fit may adjust: ``stiffness_y`` and ``damping_y`` on
by (fitting one gives an isotropic segment its own, starting from its bx value), and the
elongation's ``axial_*`` on the segments that have it (docs/model.md section 9)."""

ACTUATOR_PARAMETERS = ("gain", "tau_up", "tau_down", "delay")
"""PressureLag fields a fit may adjust."""

TENDON_PARAMETERS = ("tendon_gain", "friction")
"""Tendons' quantities a fit may adjust, one per tendon (module docstring)."""

MAX_FRICTION = 1.0
"""Default upper bound on a fitted capstan coefficient μ [-] (guides run 0.05-0.5)."""

RELAXATION = ("relaxation_stiffness", "relaxation_time")
"""The entries ``relaxation`` adds for each viscoelastic branch."""

RELAXATION_FLOOR = 1e-3
"""A branch's stiffness may fall to this fraction of its initial value by default (÷ 1000,
not ÷ :data:`DEFAULT_RANGE`), so a fit on data without relaxation can switch the branch
off and match the elastic fit."""

RELAXATION_GUESS = (0.5, 0.2)
"""The initial branch of a segment without one: stiffness 0.5 × the segment's [N·m/rad]
and time constant 0.2 s (the middle of the ÷/× 10 range a branch's time constant of a
soft elastomer finger, 0.02 to 2 s, is fitted within by default)."""

PARAMETERS = (
    *SEGMENT_PARAMETERS,
    *SPATIAL_PARAMETERS,
    *ACTUATOR_PARAMETERS,
    *TENDON_PARAMETERS,
    "offset",
    "relaxation",
)
"""Every name :func:`parametrise` accepts (each also as ``NAME:shared``)."""

UNITS = {
    "stiffness": "N·m/rad",
    "damping": "N·m·s/rad",
    "mass": "kg",
    "inertia": "kg·m²",
    "stiffness_y": "N·m/rad",
    "damping_y": "N·m·s/rad",
    "axial_stiffness": "N·m",
    "axial_damping": "N·m·s",
    "axial_inertia": "kg·m²",
    "gain": "N·m/Pa",
    "tau_up": "s",
    "tau_down": "s",
    "delay": "s",
    "tendon_gain": "1",
    "friction": "-",
    "offset": "input units",
    "relaxation_stiffness": "N·m/rad",
    "relaxation_time": "s",
}

DEFAULT_RANGE = 10.0
"""Default bounds of a positive parameter: its initial value divided and multiplied by this."""

MAX_DELAY = 0.5
"""Default upper bound on the delay [s]."""


@dataclass(frozen=True)
class Parameter:
    """One entry of θ.

    Attributes:
        name: the quantity (``stiffness``, ``delay``, ...).
        index: the segment (or input) it belongs to, or None for a shared one.
        log: θ = ln(value) (or ln(factor) when shared); else θ = value.
        initial: the value at θ0 (a shared positive one: the factor 1).
        lower: the lower bound on the value (or factor).
        upper: the upper bound on the value (or factor).
        branch: for a viscoelastic branch's entry (``relaxation_*``), the branch's index
            in its segment, and whether its segment has several (for the label).
    """

    name: str
    index: int | None
    log: bool
    initial: float
    lower: float
    upper: float
    branch: tuple[int, bool] | None = None

    @property
    def label(self) -> str:
        """``stiffness1`` (1-based, as the data's columns), ``stiffness:shared``, ``delay``,
        ``relaxation_time1_2`` (segment 1's second branch)."""
        if self.name == "delay":
            return "delay"
        if self.index is None:
            return f"{self.name}:shared"
        label = f"{self.name}{self.index + 1}"
        if self.branch is not None and self.branch[1]:
            label += f"_{self.branch[0] + 1}"
        return label

    @property
    def unit(self) -> str:
        """The value's unit (a shared positive parameter is a factor: 1)."""
        return "1" if self.index is None and self.log else UNITS[self.name]

    def to_theta(self, value: float) -> float:
        """The θ entry of ``value``."""
        return math.log(value) if self.log else value

    def to_value(self, theta: float) -> float:
        """The value of a θ entry."""
        return math.exp(theta) if self.log else theta


@dataclass(frozen=True)
class Parametrisation:
    """θ ↔ (arm, input offset, delay) for one initial arm.

    Attributes:
        arm: the initial arm.
        parameters: the entries of θ, in order.
    """

    arm: SoftArm
    parameters: tuple[Parameter, ...]

    @property
    def labels(self) -> list[str]:
        """The labels of θ's entries."""
        return [p.label for p in self.parameters]

    def theta0(self) -> np.ndarray:
        """θ at the initial arm."""
        return np.array([p.to_theta(p.initial) for p in self.parameters])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) bounds on θ."""
        lower = [p.to_theta(p.lower) if p.log else p.lower for p in self.parameters]
        upper = [p.to_theta(p.upper) if p.log else p.upper for p in self.parameters]
        return np.array(lower), np.array(upper)

    def values(self, theta: np.ndarray) -> dict[str, float]:
        """Label -> value (or factor) of θ."""
        return {p.label: p.to_value(float(v)) for p, v in zip(self.parameters, theta, strict=True)}

    def build(self, theta: np.ndarray) -> tuple[SoftArm, np.ndarray, float]:
        """The arm of θ, the input offset (shape (m,)) and the delay [s].

        The arm's actuator keeps its own delay; the caller replays the input shifted by
        the returned delay instead (a fitted delay need not be a whole period).
        """
        arm = self.arm
        spatial = [
            name for name in SPATIAL_PARAMETERS if any(p.name == name for p in self.parameters)
        ]
        seg = {name: _initial(arm, name) for name in (*SEGMENT_PARAMETERS, *spatial)}
        act: dict[str, np.ndarray] = {}
        lag = arm.actuator
        if isinstance(lag, PressureLag):
            for name in ("gain", "tau_up", "tau_down"):
                act[name] = np.array(getattr(lag, name), dtype=float).copy()
        if isinstance(lag, Tendons):
            m = lag.n_tendons
            act["tendon_gain"] = np.ones(m)
            act["friction"] = np.broadcast_to(np.asarray(lag.friction, dtype=float), (m,)).copy()
        m = 0 if lag is None else lag.n_inputs
        offset = np.zeros(arm.n_coordinates if lag is None else m)
        delay = float(getattr(lag, "delay", 0.0))
        for p, th in zip(self.parameters, theta, strict=True):
            value = p.to_value(float(th))
            target = seg.get(p.name, act.get(p.name))
            if p.name == "delay":
                delay = value
            elif p.name == "offset":
                if p.index is None:
                    offset[:] = value
                else:
                    offset[p.index] = value
            elif target is not None:
                if p.index is None and not p.log:  # one value for all (friction:shared)
                    target[:] = value
                elif p.index is None:
                    target *= value
                else:
                    target[p.index] = value
        branches = _relaxation_of(arm, any(p.name in RELAXATION for p in self.parameters))
        for p, th in zip(self.parameters, theta, strict=True):
            if p.name in RELAXATION:
                column = RELAXATION.index(p.name)
                value = p.to_value(float(th))
                for i, segment_branches in enumerate(branches):
                    for j, pair in enumerate(segment_branches):
                        if p.index is None:
                            pair[column] *= value
                        elif p.index == i and p.branch is not None and p.branch[0] == j:
                            pair[column] = value
        segments = tuple(
            dataclasses.replace(
                s,
                **cast(dict[str, Any], {k: float(v[i]) for k, v in seg.items()}),
                viscoelastic=tuple((k, tau) for k, tau in branches[i]),
            )
            for i, s in enumerate(arm.segments)
        )
        actuator = arm.actuator
        if isinstance(lag, PressureLag) and act:
            changes: dict[str, Any] = {k: tuple(map(float, v)) for k, v in act.items()}
            actuator = dataclasses.replace(lag, **changes)
        elif isinstance(lag, Tendons):
            offsets = np.asarray(lag.offsets, dtype=float)
            gains = act["tendon_gain"].reshape((-1,) + (1,) * (offsets.ndim - 1))
            actuator = dataclasses.replace(
                lag, offsets=offsets * gains, friction=tuple(map(float, act["friction"]))
            )
        return SoftArm(segments=segments, gravity=arm.gravity, actuator=actuator), offset, delay


def _relaxation_of(arm: SoftArm, fitted: bool) -> list[list[list[float]]]:
    """Each segment's branches as mutable [stiffness, time_constant] pairs: the arm's, or,
    when ``relaxation`` is fitted on an arm without any, one :data:`RELAXATION_GUESS`
    branch per segment."""
    if fitted and not arm.is_viscoelastic:
        k, tau = RELAXATION_GUESS
        return [[[k * s.stiffness, tau]] for s in arm.segments]
    return [[list(pair) for pair in s.viscoelastic] for s in arm.segments]


def _relaxation_entries(
    arm: SoftArm, shared: bool, bounds: Mapping[str, tuple[float, float]]
) -> list[Parameter]:
    """The entries of ``relaxation`` (two per branch; two factors when shared), bounded by
    ``bounds["relaxation_stiffness"]`` and ``bounds["relaxation_time"]`` when given."""
    branches = _relaxation_of(arm, True)
    if any(s.stiffness <= 0.0 for s in arm.segments) and not arm.is_viscoelastic:
        raise InvalidParameterError(
            "parameter 'relaxation' starts each branch at 0.5 × its segment's stiffness, so "
            "every segment's stiffness must be > 0; give [[segments.viscoelastic]] guesses"
        )
    suffix = ":shared" if shared else ""
    given = {name: bounds.get(name + suffix, bounds.get(name)) for name in RELAXATION}

    def bounded(name: str, value: float) -> tuple[float, float] | None:
        if given[name] is None and name == "relaxation_stiffness":
            return (value * RELAXATION_FLOOR, value * DEFAULT_RANGE)
        return given[name]

    if shared:
        return [_entry(name, None, True, 1.0, bounded(name, 1.0)) for name in RELAXATION]
    entries = []
    for i, segment_branches in enumerate(branches):
        several = len(segment_branches) > 1
        for j, pair in enumerate(segment_branches):
            for name, value in zip(RELAXATION, pair, strict=True):
                entry = _entry(name, i, True, float(value), bounded(name, float(value)))
                entries.append(dataclasses.replace(entry, branch=(j, several)))
    return entries


def _owners(arm: SoftArm, name: str) -> list[int]:
    """The segments that have the field ``name`` (every one, but the elongation's fields
    only on the spatial segments with elongation).

    Raises:
        InvalidParameterError: a spatial field on a planar arm, an axial one on an arm
            without elongation.
    """
    if name in TENDON_PARAMETERS:
        return list(range(_tendons(arm, name).n_tendons))
    if name not in SPATIAL_PARAMETERS:
        return list(range(arm.n_segments))
    if not arm.is_spatial:
        raise InvalidParameterError(
            f"parameter {name!r} belongs to a spatial segment, but the arm is planar; "
            f"a planar arm's parameters are {', '.join(SEGMENT_PARAMETERS)} (and its actuator's)"
        )
    owners = [i for i, s in enumerate(arm.segments) if s.elongation or not name.startswith("axial")]
    if not owners:
        raise InvalidParameterError(
            f"parameter {name!r} acts on the elongation e, but no segment of the arm has "
            "elongation = true"
        )
    return owners


def _initial(arm: SoftArm, name: str) -> np.ndarray:
    """The per-segment values of a segment field, per input (or coordinate) of the
    actuator's, in the arm (a spatial segment's by fields where not given: its bx ones)."""
    if name in SEGMENT_PARAMETERS:
        return np.array([getattr(s, name) for s in arm.segments], dtype=float)
    if name in ("stiffness_y", "damping_y"):
        column = 0 if name == "stiffness_y" else 1
        return np.array([_by_values(s)[column] for s in arm.segments], dtype=float)
    if name in SPATIAL_PARAMETERS:
        return np.array([getattr(s, name) for s in arm.segments], dtype=float)
    lag = arm.actuator
    if name == "offset":
        return np.zeros(arm.n_coordinates if lag is None else lag.n_inputs)
    if name == "tendon_gain":
        return np.ones(_tendons(arm, name).n_tendons)
    if name == "friction":
        tendons = _tendons(arm, name)
        return np.broadcast_to(np.asarray(tendons.friction, dtype=float), (tendons.n_tendons,))
    if not isinstance(lag, PressureLag):
        kind = "the ideal torque input" if lag is None else type(lag).__name__
        raise InvalidParameterError(
            f"parameter {name!r} belongs to a PressureLag actuator, but the arm has {kind}; "
            'give an arm file with [segments.actuator] type = "pressure_lag"'
        )
    if name == "delay":
        return np.array([lag.delay])
    if lag.instantaneous and name in ("tau_up", "tau_down"):
        raise InvalidParameterError(
            f"parameter {name!r}: the arm's chambers have no lag (tau_up = tau_down = 0); give "
            "positive initial time constants in the arm file"
        )
    values = np.array(getattr(lag, name), dtype=float)
    return values[: arm.n_segments] if values.ndim else np.full(arm.n_segments, float(values))


def _tendons(arm: SoftArm, name: str) -> Tendons:
    """The arm's tendons, for a tendon parameter.

    Raises:
        InvalidParameterError: the arm has no tendons.
    """
    if not isinstance(arm.actuator, Tendons):
        kind = "the ideal torque input" if arm.actuator is None else type(arm.actuator).__name__
        raise InvalidParameterError(
            f"parameter {name!r} belongs to Tendons, but the arm has {kind}; give an arm "
            "file with [[tendons]] tables"
        )
    return arm.actuator


def _by_values(segment: Segment) -> tuple[float, float]:
    """A segment's stiffness [N·m/rad] and damping [N·m·s/rad] on by (its bx values where
    ``stiffness_y``/``damping_y`` are not given)."""
    ky = segment.stiffness if segment.stiffness_y is None else segment.stiffness_y
    dy = segment.damping if segment.damping_y is None else segment.damping_y
    return ky, dy


def parametrise(
    arm: SoftArm,
    names: Sequence[str],
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> Parametrisation:
    """The parametrisation of ``names`` (``"stiffness"``, ``"mass:shared"``, ...) for ``arm``.

    Args:
        arm: the initial arm (the initial guess).
        names: parameter names, each of :data:`PARAMETERS`, optionally ``NAME:shared``.
        bounds: ``{name: (lower, upper)}`` on the values (a shared positive parameter's
            bounds are on its factor); default: a positive parameter within its initial
            value ÷ and × :data:`DEFAULT_RANGE`, the delay in [0, :data:`MAX_DELAY`] s,
            an offset unbounded.

    Raises:
        InvalidParameterError: an unknown name (with the closest valid one), a name given
            twice, a parameter the arm does not have, a positive one whose initial value
            is 0, or bounds that exclude the initial guess.
    """
    if isinstance(names, str) or not names:
        raise InvalidParameterError(
            f"parameters must be a non-empty sequence of names, got {names!r}"
        )
    bounds = dict(bounds or {})
    bounded = (*PARAMETERS, *RELAXATION)
    for key in bounds:
        if key.partition(":")[0] not in bounded:
            raise InvalidParameterError(
                f"bounds: unknown parameter {key!r}{did_you_mean(key, bounded)} "
                f"(known: {', '.join(bounded)})"
            )
    entries: list[Parameter] = []
    seen: set[str] = set()
    for raw in names:
        name, _, mode = str(raw).strip().partition(":")
        if name not in PARAMETERS:
            raise InvalidParameterError(
                f"unknown parameter {raw!r}{did_you_mean(name, PARAMETERS)} "
                f"(known: {', '.join(PARAMETERS)}, each also as NAME:shared)"
            )
        if mode not in ("", "shared"):
            raise InvalidParameterError(
                f"parameter {raw!r}: the only qualifier is ':shared', got {mode!r}"
            )
        if name in seen:
            raise InvalidParameterError(f"parameter {name!r} is given twice")
        seen.add(name)
        if name == "relaxation" and arm.is_spatial:
            raise InvalidParameterError(
                "parameter 'relaxation': viscoelastic branches are planar segments' only, "
                "and the arm is spatial"
            )
        if name == "relaxation":
            entries += _relaxation_entries(arm, mode == "shared", bounds)
            continue
        owners = _owners(arm, name)
        initial = _initial(arm, name)
        if name in SPATIAL_PARAMETERS:
            initial = initial[owners]
        if name == "friction" and np.any(initial <= 0.0):
            raise InvalidParameterError(
                f"parameter 'friction' starts from the arm's capstan coefficients, got "
                f"{initial.tolist()} [-]: a tendon with μ = 0 has no friction state, so its μ "
                "cannot move from there; give each tendon a positive guess (friction = 0.05)"
            )
        log = name not in ("delay", "offset", "friction")
        if log and np.any(initial <= 0.0):
            raise InvalidParameterError(
                f"parameter {name!r} is fitted in log space, so its initial value must be > 0, "
                f"got {initial.tolist()} [{UNITS[name]}] in the arm; set a positive guess"
            )
        shared = mode == "shared" or name == "delay"
        given = bounds.get(raw, bounds.get(name))
        if name == "friction" and given is not None and float(given[0]) < 0.0:
            raise InvalidParameterError(
                f"bounds of {raw} must keep μ >= 0 (a capstan coefficient), got lower = "
                f"{float(given[0]):g}"
            )
        if shared:
            start = 1.0 if log else float(initial[0] if name in ("delay", "friction") else 0.0)
            if name == "friction" and given is None:
                given = (0.0, MAX_FRICTION)
            entries.append(_entry(name, None, log, start, given))
        else:
            indices = owners if name in SPATIAL_PARAMETERS else range(initial.shape[0])
            if name == "friction" and given is None:
                given = (0.0, MAX_FRICTION)
            entries += [
                _entry(name, i, log, float(v), given) for i, v in zip(indices, initial, strict=True)
            ]
    return Parametrisation(arm, tuple(entries))


def _entry(
    name: str, index: int | None, log: bool, initial: float, given: tuple[float, float] | None
) -> Parameter:
    if given is not None:
        lower, upper = (float(v) for v in given)
    elif log:
        lower, upper = initial / DEFAULT_RANGE, initial * DEFAULT_RANGE
    elif name == "delay":
        lower, upper = 0.0, MAX_DELAY
    else:
        lower, upper = -math.inf, math.inf
    probe = Parameter(name, index, log, initial, lower, upper)
    if not lower < upper or (log and lower <= 0.0):
        raise InvalidParameterError(
            f"bounds of {probe.label} must satisfy 0 < lower < upper for a positive parameter "
            f"(lower < upper otherwise), got ({lower:g}, {upper:g})"
        )
    if not lower <= initial <= upper:
        raise InvalidParameterError(
            f"bounds of {probe.label} exclude its initial guess: {initial:g} [{probe.unit}] is "
            f"not in [{lower:g}, {upper:g}]"
        )
    return probe
