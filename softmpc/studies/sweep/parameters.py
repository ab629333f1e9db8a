"""What a study can sweep or draw: the plant's scales, the simulation's settings, and every
registered controller's real-valued settings, by dotted name (:data:`PARAMETERS`).

A parameter is ``<target>.<key>``: ``plant.mass_scale`` and the other plant scales,
``sim.physics_dt`` and ``sim.integrator``, and for each controller of
:data:`softmpc.controllers.CONTROLLERS` parameters derived from its defaults
(:attr:`~softmpc.controllers.ControllerEntry.defaults`), so a controller registered there
is sweepable without a line here:

* ``<controller>.<key>`` for a setting whose default is a float (``pid.kp``,
  ``computed-torque.kd``, ``integral-mpc.ki``), and for ``tau_min``/``tau_max`` [N·m];
* ``<controller>.<key>`` for a setting whose default is a sequence of numbers (the MPC
  weights ``mpc.psi_q``): the same value on every entry;
* ``<controller>.<key>_scale`` for such a sequence: a factor on every entry.

Integer settings (``mpc.horizon``) are not sweepable: a study sets them per controller in
``[controllers.<name>]``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from softmpc._validation import as_real, positive, unknown_name
from softmpc.controllers import CONTROLLERS, ControllerEntry
from softmpc.errors import ConfigError
from softmpc.sim.integrators import INTEGRATORS

__all__ = [
    "LIMIT_KEYS",
    "PARAMETERS",
    "ParameterValue",
    "SweepParameter",
    "integrator_name",
    "sweep_parameter",
]

ParameterValue = float | str
"""The value of a parameter at one point: a number, or a name (``sim.integrator``)."""

LIMIT_KEYS = ("tau_min", "tau_max")
"""The builder's input limits [N·m]: settings of every controller besides its defaults."""


def integrator_name(value: object, where: str) -> str:
    """``value`` as a name of :data:`softmpc.sim.integrators.INTEGRATORS`.

    Raises:
        ConfigError: not a string, or not a registered integrator (with the closest names).
    """
    if not isinstance(value, str):
        raise ConfigError(
            f"{where} must be an integrator name ({', '.join(INTEGRATORS)}), got "
            f"{type(value).__name__} {value!r}"
        )
    if value not in INTEGRATORS:
        raise ConfigError(f"{where}: {unknown_name('integrator', value, INTEGRATORS)}")
    return value


def _set(settings: dict[str, Any], key: str, value: ParameterValue) -> None:
    settings[key] = value


def _uniform(settings: dict[str, Any], key: str, value: ParameterValue) -> None:
    # As many entries as the controller's current setting (one weight per horizon step).
    settings[key] = (value,) * len(settings[key])


def _scale(settings: dict[str, Any], key: str, value: ParameterValue) -> None:
    weights = key.removesuffix("_scale")
    settings[weights] = tuple(float(w) * float(value) for w in settings[weights])


@dataclass(frozen=True)
class SweepParameter:
    """A parameter a study can sweep, draw or fix.

    Attributes:
        name: dotted name, ``<target>.<key>`` (``plant.mass_scale``, ``pid.kp``).
        target: what it changes: ``"plant"``, ``"sim"``, or a controller's registry name.
        key: the setting it changes within the target (for ``<key>_scale``, the sequence
            setting it scales is ``key`` without the suffix).
        description: one line, with the unit in brackets where it has one.
        check: validator ``(value, where) -> value`` (numbers come back as float).
        apply: ``(settings, key, value)``: how a controller parameter changes the
            controller's settings (default: ``settings[key] = value``).
        numeric: whether the values are numbers (only numbers can be drawn at random).
    """

    name: str
    target: str
    key: str
    description: str
    check: Callable[[object, str], ParameterValue] = positive
    apply: Callable[[dict[str, Any], str, ParameterValue], None] = _set
    numeric: bool = True


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _controller_parameters(entry: ControllerEntry) -> Iterator[SweepParameter]:
    """The parameters of one registered controller, derived from its defaults."""
    name, label = entry.name, entry.label
    for key, default in entry.defaults.items():
        if isinstance(default, float):
            yield SweepParameter(
                f"{name}.{key}", name, key, f"{label}'s {key} (default {default:g})", as_real
            )
        elif isinstance(default, (tuple, list)) and default and all(map(_is_number, default)):
            shown = ", ".join(f"{w:g}" for w in default)
            yield SweepParameter(
                f"{name}.{key}",
                name,
                key,
                f"{label}'s {key}, the same value on every entry (default {shown})",
                as_real,
                _uniform,
            )
            yield SweepParameter(
                f"{name}.{key}_scale",
                name,
                f"{key}_scale",
                f"factor on {label}'s {key}",
                positive,
                _scale,
            )
    for key in LIMIT_KEYS:
        yield SweepParameter(
            f"{name}.{key}", name, key, f"{label}'s input limit {key}, every segment [N·m]", as_real
        )


def _all_parameters() -> dict[str, SweepParameter]:
    fixed = [
        SweepParameter(
            "plant.mass_scale", "plant", "mass", "factor on every segment mass of the plant"
        ),
        SweepParameter(
            "plant.stiffness_scale",
            "plant",
            "stiffness",
            "factor on every segment stiffness of the plant",
        ),
        SweepParameter(
            "plant.damping_scale",
            "plant",
            "damping",
            "factor on every segment damping of the plant",
        ),
        SweepParameter(
            "sim.physics_dt",
            "sim",
            "physics_dt",
            "the integrator's step [s] (exprb43: its coarsest substep)",
        ),
        SweepParameter(
            "sim.integrator",
            "sim",
            "integrator",
            f"the plant's integrator, one of {', '.join(INTEGRATORS)}",
            integrator_name,
            numeric=False,
        ),
    ]
    derived = [  # the actuator's controllers command pressures: not in a torque sweep
        p
        for entry in CONTROLLERS.values()
        if "actuator" not in entry.tags
        for p in _controller_parameters(entry)
    ]
    return {p.name: p for p in (*fixed, *derived)}


PARAMETERS: Mapping[str, SweepParameter] = _all_parameters()
"""Every parameter a study may name, by dotted name (module docstring). A controller's
parameters are applied in this order, so ``mpc.psi_q`` comes before ``mpc.psi_q_scale``."""


def sweep_parameter(name: str, where: str) -> SweepParameter:
    """The parameter ``name``.

    Raises:
        ConfigError: an unknown name (``where: unknown parameter ...; did you mean ...``).
    """
    if name not in PARAMETERS:
        raise ConfigError(f"{where}: {unknown_name('parameter', name, PARAMETERS)}")
    return PARAMETERS[name]
