"""The one controller registry: every controller by name, with tags and one builder signature.

Each controller module registers its controller next to its definition::

    @CONTROLLERS.add("mpc", label="MPC", tags=("paper",))
    def _build(model, *, dt, tau_min=None, tau_max=None, **settings):
        return AnalyticMPC(model, dt=dt, **settings)

Every builder has the signature ``build(model, *, dt, tau_min=None, tau_max=None,
**settings) -> Controller``: ``model`` is the controller's own dynamics model (a
model-free controller ignores it), ``dt`` the control period [s], ``tau_min``/``tau_max``
optional input limits [N·m] (a controller without native limits is clipped by
:class:`~softmpc.controllers.saturation.Saturated`), ``settings`` overrides of the
controller's defaults. The defaults are the controller's own constructor defaults (the
paper's settings for the paper's controllers), so they are written once.

Subsets are tags, never second registries (``CONTROLLERS.names("paper")`` are the two
controllers of the paper's study, ``softmpc reproduce``).
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from softmpc.controllers.base import Controller
from softmpc.errors import InvalidParameterError

__all__ = ["CONTROLLERS", "ControllerBuilder", "ControllerEntry", "ControllerRegistry"]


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
        tags: subsets this controller belongs to (``"paper"``, ``"model-based"``, ...).
        description: one line for ``softmpc run --help`` and the docs.
    """

    name: str
    label: str
    build: ControllerBuilder
    tags: frozenset[str] = field(default_factory=frozenset)
    description: str = ""


class ControllerRegistry(Mapping[str, ControllerEntry]):
    """Name -> :class:`ControllerEntry`, in registration order, with tag subsets."""

    def __init__(self) -> None:
        self._entries: dict[str, ControllerEntry] = {}

    def add(
        self,
        name: str,
        *,
        label: str,
        tags: tuple[str, ...] = (),
        description: str = "",
    ) -> Callable[[ControllerBuilder], ControllerBuilder]:
        """Decorator registering ``build`` under ``name`` (a name is registered once)."""

        def register(build: ControllerBuilder) -> ControllerBuilder:
            if name in self._entries:
                raise RuntimeError(f"controller {name!r} is registered twice")  # a code bug
            self._entries[name] = ControllerEntry(name, label, build, frozenset(tags), description)
            return build

        return register

    def __getitem__(self, name: str) -> ControllerEntry:
        try:
            return self._entries[name]
        except KeyError:
            raise InvalidParameterError(self._unknown(name)) from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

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

    def _unknown(self, name: object) -> str:
        known = list(self._entries)
        close = difflib.get_close_matches(str(name), known, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        return f"controller must be one of {known}, got {name!r}{hint}"


CONTROLLERS = ControllerRegistry()
"""Every controller softmpc ships, registered by its own module (``controllers/*.py``)."""
