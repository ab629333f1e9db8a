"""The one controller registry: every controller by name, with tags and one builder.

Each controller module registers its controller next to its definition, in one call::

    CONTROLLERS.add("mpc", label="MPC", color="tab:blue", controller=AnalyticMPC,
                    limits="clip", tags=("paper", "model-based"), description="...")

Every entry builds through one signature, ``entry.build(model, *, dt, tau_min=None,
tau_max=None, **settings) -> Controller`` (:meth:`ControllerEntry.build`): ``model`` is the
controller's own dynamics model (a plant for a controller of an actuator's commands),
``dt`` the control period [s], ``tau_min``/``tau_max`` optional input limits [N·m] and
``settings`` overrides of the controller's defaults. The builder is the same for every
controller: it calls ``controller(model, dt=dt, **settings)`` (``controller(dt=dt,
**settings)`` for a model-free one, ``takes_model=False``) and treats the limits as the
entry's declared **limit policy** (:data:`LIMIT_POLICIES`) says:

* ``clip``: the controller knows no limits; with limits, its output is clipped by
  :class:`~softmpc.controllers.saturation.Saturated` (as by the actuator);
* ``native``: the limits go to the constructor (``tau_min=``, ``tau_max=``: the
  controller keeps them itself, with anti-windup or in its QP);
* ``required``: as ``native``, and a build without both limits is refused (there is no
  default box); these entries carry the tag ``needs-limits``;
* ``refuse``: the controller takes no torque limits (it commands an actuator within the
  actuator's own box); a build given limits is refused.

A controller whose limits depend on the model it is given registers a builder of its
own (``build=``, the signature above), called after the policy's refusals with the limits
to apply itself: NonlinearMPC, whose limits are its command box u_min/u_max on an
ideal-torque plant and refused on an actuated one.

The defaults are the controller's own constructor defaults (the paper's settings for the
paper's controllers), so they are written once; :attr:`ControllerEntry.defaults` reads
them from the constructor's signature, for the records of a study (``metrics.json``) and
the documentation.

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
from typing import Any, Literal, Protocol

from softmpc._registry import Registry
from softmpc.controllers.base import Controller
from softmpc.controllers.saturation import Saturated, limited
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import SoftArm

__all__ = [
    "CONTROLLERS",
    "LIMIT_POLICIES",
    "NEEDS_LIMITS_TAG",
    "ControllerBuilder",
    "ControllerEntry",
    "ControllerRegistry",
    "LimitPolicy",
    "constructor_defaults",
    "refuse_limits",
]

LimitPolicy = Literal["clip", "native", "required", "refuse"]
"""How a controller treats input limits (the module docstring)."""

LIMIT_POLICIES: tuple[LimitPolicy, ...] = ("clip", "native", "required", "refuse")
"""Every limit policy."""

NEEDS_LIMITS_TAG = "needs-limits"
"""The tag of the entries whose limit policy is ``required``."""

_BUILDER_ARGUMENTS = frozenset({"dt", "tau_min", "tau_max"})
"""The builder's own keywords: not settings, so not in :attr:`ControllerEntry.defaults`."""

_NOT_SETTINGS = _BUILDER_ARGUMENTS | {"compiled"}
"""Keywords that are not settings: the builder's, and ``compiled`` (whether a law runs in the
compiled core: how the controller computes, not what)."""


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


def refuse_limits(name: str, tau_min: Any, tau_max: Any) -> None:
    """Refuse torque limits for ``name``, a controller that commands an actuator.

    Raises:
        InvalidParameterError: tau_min or tau_max is given.
    """
    if tau_min is not None or tau_max is not None:
        raise InvalidParameterError(
            f"{name} commands the actuator within its own box; torque limits do not apply, "
            f"got tau_min = {tau_min!r} and tau_max = {tau_max!r}"
        )


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller.

    Attributes:
        name: the registry key and CLI name (``"mpc"``).
        label: the name in figures and tables (``"MPC"``).
        controller: the class the entry builds (None only with a ``builder``).
        limits: the limit policy (module docstring): ``"clip"``, ``"native"``,
            ``"required"`` or ``"refuse"``.
        takes_model: False for a model-free controller (built without the model).
        builder: the entry's own builder (module docstring), given the limits after the
            policy's refusals, or None for the generic one.
        tags: subsets this controller belongs to (``"paper"``, ``"model-based"``,
            ``"actuator"``; ``"needs-limits"`` for the limit policy ``required``).
        description: one line for ``softmpc run --help`` and the docs.
        defaults: the settings a build without overrides uses: the keyword defaults of the
            controller's constructor except dt, tau_min and tau_max (the paper's settings
            for the paper's controllers).
        color: its line colour in every figure (a Matplotlib colour, ``"tab:blue"``), or
            None for the colour cycle's next.
        class_name: the name of the class the entry builds (``"AnalyticMPC"``; the label
            when no class was given).
    """

    name: str
    label: str
    controller: Callable[..., Any] | None
    limits: LimitPolicy
    takes_model: bool = True
    builder: ControllerBuilder | None = None
    tags: frozenset[str] = field(default_factory=frozenset)
    description: str = ""
    defaults: Mapping[str, Any] = field(default_factory=dict)
    color: str | None = None
    class_name: str = ""

    def build(
        self,
        model: Any,
        *,
        dt: float,
        tau_min: Any = None,
        tau_max: Any = None,
        **settings: Any,
    ) -> Controller:
        """A fresh controller for ``model`` at the control period ``dt`` [s].

        Args:
            model: the controller's model (ignored by a model-free controller).
            dt: the control period [s].
            tau_min: lower input limit [N·m] (scalar or (n,)), or None.
            tau_max: upper input limit [N·m], or None.
            **settings: overrides of the controller's defaults.

        Raises:
            InvalidParameterError: limits the policy refuses (none for ``required``, any
                for ``refuse``, only one of the two for ``clip``), or a setting the
                controller rejects.
        """
        if self.limits == "refuse":
            refuse_limits(self.name, tau_min, tau_max)
        elif self.limits == "required" and not limited(tau_min, tau_max):
            raise InvalidParameterError(
                f"{self.name} needs input limits: give tau_min and tau_max [N·m] "
                f"({self.class_name} keeps τ within them), got tau_min = {tau_min!r} and "
                f"tau_max = {tau_max!r}"
            )
        if self.builder is not None:
            return self.builder(model, dt=dt, tau_min=tau_min, tau_max=tau_max, **settings)
        assert self.controller is not None  # ControllerRegistry.add: a class or a builder
        if self.limits in ("native", "required"):
            settings = {"tau_min": tau_min, "tau_max": tau_max, **settings}
        made: Controller = (
            self.controller(model, dt=dt, **settings)
            if self.takes_model
            else self.controller(dt=dt, **settings)
        )
        if self.limits == "clip" and limited(tau_min, tau_max):
            return Saturated(made, tau_min=tau_min, tau_max=tau_max)
        return made


def constructor_defaults(cls: Callable[..., Any]) -> dict[str, Any]:
    """The keyword defaults of ``cls``'s constructor, except dt, tau_min, tau_max and
    compiled.

    Args:
        cls: a controller class (or any callable with a signature).

    Returns:
        Parameter name -> default value, in the signature's order.
    """
    return {
        name: parameter.default
        for name, parameter in inspect.signature(cls).parameters.items()
        if parameter.default is not inspect.Parameter.empty and name not in _NOT_SETTINGS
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
        limits: LimitPolicy,
        controller: Callable[..., Any] | None = None,
        takes_model: bool = True,
        build: ControllerBuilder | None = None,
        color: str | None = None,
        tags: tuple[str, ...] = (),
        description: str = "",
    ) -> ControllerEntry:
        """Register a controller under ``name`` (a name is registered once).

        Args:
            name: the registry key and CLI name (hyphens, ``"constrained-mpc"``).
            label: the name in figures and tables.
            limits: the limit policy (module docstring).
            controller: the class the entry builds; its constructor's keyword defaults
                become :attr:`ControllerEntry.defaults` and its name
                :attr:`ControllerEntry.class_name` (None, with ``build``: no defaults
                recorded, the label).
            takes_model: False for a model-free controller (built without the model).
            build: a builder of the entry's own, for a controller whose limits depend on
                the model it is given (None: the generic builder).
            color: its line colour in every figure (None: the colour cycle's next).
            tags: the subsets the controller belongs to.
            description: one line for the command line's help and the docs.

        Returns:
            The entry.

        Raises:
            RuntimeError: a name registered twice, an unknown limit policy, or neither a
                class nor a builder (mistakes in the registering code).
        """
        if limits not in LIMIT_POLICIES:
            raise RuntimeError(
                f"controller {name!r}: limits must be one of {list(LIMIT_POLICIES)}, got {limits!r}"
            )
        if controller is None and build is None:
            raise RuntimeError(f"controller {name!r}: give the controller class or a builder")
        policy_tags = {NEEDS_LIMITS_TAG} if limits == "required" else set()
        entry = ControllerEntry(
            name,
            label,
            controller,
            limits,
            takes_model=takes_model,
            builder=build,
            tags=frozenset(tags) | policy_tags,
            description=description,
            defaults={} if controller is None else constructor_defaults(controller),
            color=color,
            class_name=label if controller is None else controller.__name__,
        )
        self._register(name, entry)
        return entry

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
        """A fresh controller ``name`` for ``model`` at the control period ``dt`` [s]
        (:meth:`ControllerEntry.build`).

        Raises:
            InvalidParameterError: an unknown name (the message lists the known ones and
                the closest match), limits the controller's policy refuses, or a setting
                the controller rejects.
        """
        return self[name].build(model, dt=dt, tau_min=tau_min, tau_max=tau_max, **settings)


CONTROLLERS = ControllerRegistry()
"""Every controller softmpc ships, registered by its own module (``controllers/*.py``)."""


def require_torque_input(arm: SoftArm, *, needed_by: str | None = None) -> None:
    """Refuse an arm with an actuator where torque controllers are to run on it directly.

    A study or command that builds its controllers on the arm's dynamics
    (:meth:`ControllerRegistry.build`) feeds the arm generalized torques [N·m]; an arm whose
    segments carry an actuator takes that actuator's commands (pressures [Pa], valve
    openings), so such a caller refuses the arm instead of feeding it torques.
    (:func:`~softmpc.controllers.for_plant.plant_controller` is the builder for an actuated
    arm: it wraps a torque controller to command the actuator.)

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
        "commands are not torques, but this command runs torque controllers [N·m] on it; "
        "simulate it from Python with softmpc.Plant(dyn) and a controller that returns "
        "the actuator's commands (docs/actuation.md)"
    )
