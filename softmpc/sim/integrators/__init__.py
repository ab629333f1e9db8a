"""Plant integrators behind one protocol, by name: ``INTEGRATORS["exprb43"]``.

Each integrator is one class in its own module (:mod:`.dp5`, :mod:`.exprb43`,
:mod:`.radau`) implementing :class:`~softmpc.sim.integrators.base.Integrator`; adding one is
its module plus one line here. :func:`default_integrator` picks the one
:func:`softmpc.simulate` uses when none is named.
"""

from __future__ import annotations

from softmpc.errors import InvalidParameterError
from softmpc.sim.integrators.base import Integrator
from softmpc.sim.integrators.dp5 import DormandPrince5
from softmpc.sim.integrators.exprb43 import Exprb43
from softmpc.sim.integrators.radau import Radau
from softmpc.sim.integrators.selection import default_integrator

__all__ = ["INTEGRATORS", "Integrator", "default_integrator", "integrator_class"]

INTEGRATORS: dict[str, type[Integrator]] = {
    cls.name: cls for cls in (DormandPrince5, Exprb43, Radau)
}
"""Integrator name -> class (``simulate(..., integrator=NAME)``, ``softmpc run --integrator``)."""


def integrator_class(name: object) -> type[Integrator]:
    """The integrator registered as ``name``.

    Raises:
        InvalidParameterError: an unknown name (the message lists the known ones).
    """
    if not isinstance(name, str) or name not in INTEGRATORS:
        raise InvalidParameterError(
            f"integrator must be one of {tuple(INTEGRATORS)} (or None for the default), "
            f"got {name!r}"
        )
    return INTEGRATORS[name]
