"""A study's controllers, built through the one registry :data:`softmpc.controllers.CONTROLLERS`.

A controller's settings at a point are, in order: its registry defaults
(:attr:`~softmpc.controllers.ControllerEntry.defaults`, the paper's settings for the
paper's controllers), the study's ``[controllers.<name>]`` table, then the point's values
of the controller's parameters (:data:`~softmpc.studies.sweep.parameters.PARAMETERS`
whose target is its name). ``tau_min`` and ``tau_max`` go to the builder as its limits.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from softmpc.controllers import CONTROLLERS
from softmpc.studies.sweep.parameters import LIMIT_KEYS, PARAMETERS, ParameterValue

if TYPE_CHECKING:
    from softmpc.controllers.base import Controller

__all__ = ["build_controller", "controller_settings", "settable_keys"]


def settable_keys(name: str) -> tuple[str, ...]:
    """The keys ``[controllers.<name>]`` may set: the controller's defaults and the limits.

    Raises:
        InvalidParameterError: ``name`` is not registered (with the closest name).
    """
    return (*CONTROLLERS[name].defaults, *LIMIT_KEYS)


def controller_settings(
    name: str, overrides: Mapping[str, Any], values: Mapping[str, ParameterValue]
) -> dict[str, Any]:
    """The settings of controller ``name`` at one point (module docstring).

    Args:
        name: a registered controller name.
        overrides: the study's ``[controllers.<name>]`` settings.
        values: the point's parameter values by dotted name (others are ignored).

    Returns:
        Setting name -> value, the limits included when given.
    """
    settings = {**CONTROLLERS[name].defaults, **overrides}
    for param in PARAMETERS.values():
        if param.target == name and param.name in values:
            param.apply(settings, param.key, values[param.name])
    return settings


def build_controller(
    name: str,
    model: Any,
    *,
    control_dt: float,
    overrides: Mapping[str, Any],
    values: Mapping[str, ParameterValue],
) -> Controller:
    """A fresh controller ``name`` on ``model`` with its settings at one point.

    Args:
        name: a registered controller name.
        model: the controller's (nominal) dynamics model.
        control_dt: the control period [s].
        overrides: as :func:`controller_settings`.
        values: as :func:`controller_settings`.

    Raises:
        InvalidParameterError: the registry or the controller rejects the settings (e.g.
            ``constrained-mpc`` without ``tau_min`` and ``tau_max``).
    """
    settings = controller_settings(name, overrides, values)
    return CONTROLLERS.build(name, model, dt=control_dt, **settings)
