"""The one controller registry: every controller by name, with tags and one builder signature.

Each controller module registers its controller next to its definition::

    @CONTROLLERS.add("mpc", label="MPC", color="tab:blue", controller=AnalyticMPC,
                     tags=("paper",))
    def _build(model, *, dt, tau_min=None, tau_max=None, **settings):
        return AnalyticMPC(model, dt=dt, **settings)

Every builder has the signature ``build(model, *, dt, tau_min=None, tau_max=None,
**settings) -> Controller``: ``model`` is the controller's own dynamics model (a
model-free controller ignores it), ``dt`` the control period [s], ``tau_min``/``tau_max``
optional input limits [N·m] (a controller without native limits is clipped by
:class:`~softmpc.controllers.saturation.Saturated`), ``settings`` overrides of the
controller's defaults. The defaults are the controller's own constructor defaults (the
paper's settings for the paper's controllers), so they are written once;
:attr:`ControllerEntry.defaults` reads them from the constructor's signature, for the
records of a study (``metrics.json``) and the documentation.

How a controller is shown is part of its entry, written once: its ``label`` in tables
and legends, its ``class_name`` (where several MPCs compete, the class tells them apart)
and its line ``color`` in every figure
(:func:`softmpc.analysis.plots.controller_style`).

``softmpc.controllers`` imports every controller module, so the registry is complete as
soon as any part of ``softmpc.controllers`` is imported.

Subsets are tags, never second registries (``CONTROLLERS.names("paper")`` are the two
controllers of the paper's study, ``softmpc reproduce``).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from softmpc._registry import Registry
from softmpc.controllers.base import Controller
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import SoftArm

__all__ = [
    "CONTROLLERS",
    "ControllerBuilder",
    "ControllerEntry",
    "ControllerRegistry",
    "constructor_defaults",
]

_BUILDER_ARGUMENTS = frozenset({"dt", "tau_min", "tau_max"})
"""The builder's own keywords: not settings, so not in :attr:`ControllerEntry.defaults`."""


class ControllerBuilder(Protocol):
    """``build(model, *, dt, tau_min=None, tau_max=None, **settings) -> Controller``."""

    def __call__(
        self,
        model: Any,
        *,
        dt: float,
        tau_min: Any = None,
        tau_max: Any = None,
        **settings: Any,
    ) -> Controller: ...


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller.

    Attributes:
        name: the registry key and CLI name (``"mpc"``).
        label: the name in figures and tables (``"MPC"``).
        build: the builder (module docstring).
        color: its line colour in every figure (a Matplotlib colour, ``"tab:blue"``), or
            None for the colour cycle's next.
        class_name: the name of the class ``build`` makes (``"AnalyticMPC"``; the label
            when no class was given).
        tags: subsets this controller belongs to (``"paper"``, ``"model-based"``,
            ``"needs-limits"``: the builder refuses to build without tau_min and tau_max).
        description: one line for ``softmpc run --help`` and the docs.
        defaults: the settings a build without overrides uses: the keyword defaults of the
            controller's constructor except dt, tau_min and tau_max (the paper's settings
            for the paper's controllers).
    """

    name: str
    label: str
    build: ControllerBuilder
    tags: frozenset[str] = field(default_factory=frozenset)
    description: str = ""
    defaults: Mapping[str, Any] = field(default_factory=dict)
    color: str | None = None
    class_name: str = ""


def constructor_defaults(cls: Callable[..., Any]) -> dict[str, Any]:
    """The keyword defaults of ``cls``'s constructor, except dt, tau_min and tau_max.

    Args:
        cls: a controller class (or any callable with a signature).

    Returns:
        Parameter name -> default value, in the signature's order.
    """
    return {
        name: parameter.default
        for name, parameter in inspect.signature(cls).parameters.items()
        if parameter.default is not inspect.Parameter.empty and name not in _BUILDER_ARGUMENTS
    }


class ControllerRegistry(Registry[ControllerEntry]):
    """Name -> :class:`ControllerEntry`, in registration order, with tag subsets."""

    def __init__(self) -> None:
        super().__init__("controller")

    def add(
        self,
        name: str,
        *,
        label: str,
        color: str | None = None,
        controller: Callable[..., Any] | None = None,
        tags: tuple[str, ...] = (),
        description: str = "",
    ) -> Callable[[ControllerBuilder], ControllerBuilder]:
        """Decorator registering ``build`` under ``name`` (a name is registered once).

        Args:
            name: the registry key and CLI name (hyphens, ``"constrained-mpc"``).
            label: the name in figures and tables.
            color: its line colour in every figure (None: the colour cycle's next).
            controller: the class ``build`` makes; its constructor's keyword defaults
                become :attr:`ControllerEntry.defaults` and its name
                :attr:`ControllerEntry.class_name` (None: no defaults recorded, the label).
            tags: the subsets the controller belongs to.
            description: one line for the command line's help and the docs.
        """

        def register(build: ControllerBuilder) -> ControllerBuilder:
            defaults = {} if controller is None else constructor_defaults(controller)
            class_name = label if controller is None else controller.__name__
            self._register(
                name,
                ControllerEntry(
                    name, label, build, frozenset(tags), description, defaults, color, class_name
                ),
            )
            return build

        return register

    def names(self, tag: str | None = None) -> tuple[str, ...]:
        """The registered names, in registration order, optionally only those tagged ``tag``."""
        return tuple(n for n, e in self._entries.items() if tag is None or tag in e.tags)

    def build(
        self,
        name: str,
        model: Any,
        *,
        dt: float,
        tau_min: Any = None,
        tau_max: Any = None,
        **settings: Any,
    ) -> Controller:
        """A fresh controller ``name`` for ``model`` at the control period ``dt`` [s].

        Raises:
            InvalidParameterError: an unknown name (the message lists the known ones and
                the closest match), or a setting the controller rejects.
        """
        entry = self[name]
        return entry.build(model, dt=dt, tau_min=tau_min, tau_max=tau_max, **settings)


CONTROLLERS = ControllerRegistry()
"""Every controller softmpc ships, registered by its own module (``controllers/*.py``)."""


def require_torque_input(arm: SoftArm, *, needed_by: str | None = None) -> None:
    """Refuse an arm with an actuator for the registered controllers, which command torques.

    Every registered controller commands generalized torques [N·m]; an arm whose segments
    carry an actuator takes that actuator's commands (pressures [Pa], valve openings), so a
    study or command that pairs the two refuses the arm instead of feeding it torques.

    Args:
        arm: the arm.
        needed_by: what needs the torque input (``"softmpc reproduce's paper study"``),
            named in the message with the remedy of giving an arm without actuator
            tables; None: the message says how to simulate the actuated arm instead.

    Raises:
        InvalidParameterError: the arm has an actuator.
    """
    if arm.actuator is None:
        return
    actuator = type(arm.actuator).__name__
    if needed_by is not None:
        raise InvalidParameterError(
            f"{needed_by} runs torque controllers [N·m] on the arm, but this arm's segments "
            f"carry a {actuator} actuator, whose commands are not torques; give an arm "
            "without [segments.actuator] tables (docs/actuation.md)"
        )
    raise InvalidParameterError(
        f"this arm's segments carry a {actuator} actuator, whose "
        "commands are not torques, but the registered controllers command torques "
        "[N·m]; simulate it from Python with softmpc.Plant(dyn) and a controller that "
        "returns the actuator's commands (docs/actuation.md)"
    )
