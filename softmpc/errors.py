"""The exception tree of softmpc.

Every error the library raises on purpose derives from :class:`SoftMPCError`. Errors about
bad values or shapes also derive from :class:`ValueError`, errors about wrong types from
:class:`TypeError`, so callers that catch the builtins keep working. Messages name the
quantity, what was expected and what came, e.g. ``"q must have shape (2,), got (3,)"``.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "ConsistencyWarning",
    "ControllerError",
    "DataError",
    "DeviceError",
    "FitError",
    "IdentifiabilityWarning",
    "InvalidParameterError",
    "MissingDependencyError",
    "NonFiniteError",
    "OutputExistsError",
    "ProtocolError",
    "RunTooLongError",
    "ShapeError",
    "SimulationDiverged",
    "SoftMPCError",
    "SoftMPCTypeError",
    "SoftMPCWarning",
    "SolverError",
]


class SoftMPCError(Exception):
    """Base of every error softmpc raises on purpose."""


class InvalidParameterError(SoftMPCError, ValueError):
    """A physical or numerical parameter is out of its valid range (or not finite)."""


class ShapeError(SoftMPCError, ValueError):
    """An array has the wrong shape for the arm or controller it is used with."""


class NonFiniteError(SoftMPCError, ValueError):
    """An input array contains NaN or infinity."""


class SoftMPCTypeError(SoftMPCError, TypeError):
    """An argument has the wrong type (e.g. a string where a number is expected)."""


class ConfigError(SoftMPCError, ValueError):
    """A configuration file (TOML arm or study) is malformed: unknown key, missing field."""


class SimulationDiverged(SoftMPCError, RuntimeError):
    """The simulated state left the finite or physical range.

    The message names the time, the state and a suggested remedy (usually a smaller
    physics step).
    """


class ControllerError(SoftMPCError, RuntimeError):
    """A controller or reference returned a value of the wrong shape or a non-finite value."""


class SolverError(SoftMPCError, RuntimeError):
    """A numerical solver (e.g. the QP of the constrained MPC) failed."""


class MissingDependencyError(SoftMPCError, ImportError):
    """An optional dependency needed for this feature is not installed."""


class OutputExistsError(SoftMPCError, FileExistsError):
    """An output file or folder exists already and overwriting was not requested."""


class SoftMPCWarning(UserWarning):
    """A warning softmpc issues on purpose (e.g. running on the NumPy backend)."""


class RunTooLongError(SoftMPCError, RuntimeError):
    """A run would take longer than its wall-time budget (estimated up front or on the way)."""


class DataError(SoftMPCError, ValueError):
    """Measured data for identification are malformed: missing columns, NaN samples,
    times that do not increase, or too few samples for the parameters asked for."""


class FitError(SoftMPCError, RuntimeError):
    """An identification did not converge (the message gives its final cost)."""


class IdentifiabilityWarning(SoftMPCWarning):
    """A fitted parameter is poorly determined by the data (large standard error or a
    correlation near ±1); the message says which excitation would determine it."""


class ConsistencyWarning(SoftMPCWarning):
    """A fit's residual is not what the measurement noise alone would leave (well above the
    noise estimated from the data, or concentrated in time), so its intervals are not to
    be trusted; the message says where, the likely cause and the remedy."""


class DeviceError(SoftMPCError, RuntimeError):
    """A device (or the link to it) failed: unreachable, silent, or refused by the watchdog."""


class ProtocolError(SoftMPCError, ValueError):
    """A packet of the wire protocol is malformed: bad magic, version, kind or size."""
