"""Backends that evaluate the curvature-space dynamics: the compiled core or plain NumPy.

Both implement :class:`~softmpc.model.backends.base.DynamicsBackend` on the same Pinocchio
model of the RPPR chain; :class:`~softmpc.model.dynamics.CurvatureDynamics` picks one
(``backend="auto"``: the compiled core when it was built at install, else NumPy) and tests
compare the two through this seam.
"""

from softmpc.model.backends.base import (
    BACKENDS,
    DynamicsBackend,
    PeriodStatus,
    backend_status,
    check_data_memory,
    make_backend,
)

__all__ = [
    "BACKENDS",
    "DynamicsBackend",
    "PeriodStatus",
    "backend_status",
    "check_data_memory",
    "make_backend",
]
