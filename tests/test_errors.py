"""The exception tree: one base, each error also the matching builtin, so both catch it."""

from __future__ import annotations

import inspect

import pytest

import softmpc
import softmpc.errors
from softmpc import errors
from softmpc.errors import (
    ConfigError,
    ControllerError,
    DataError,
    DeviceError,
    FitError,
    InvalidParameterError,
    MissingDependencyError,
    NonFiniteError,
    OutputExistsError,
    ProtocolError,
    RunTooLongError,
    ShapeError,
    SimulationDiverged,
    SoftMPCError,
    SoftMPCTypeError,
    SolverError,
)

BUILTIN_OF = {
    InvalidParameterError: ValueError,
    ShapeError: ValueError,
    NonFiniteError: ValueError,
    ConfigError: ValueError,
    SoftMPCTypeError: TypeError,
    SimulationDiverged: RuntimeError,
    ControllerError: RuntimeError,
    SolverError: RuntimeError,
    MissingDependencyError: ImportError,
    OutputExistsError: FileExistsError,
    RunTooLongError: RuntimeError,
    DataError: ValueError,
    FitError: RuntimeError,
    DeviceError: RuntimeError,
    ProtocolError: ValueError,
}
"""Each error class and the builtin it must also be."""


def test_every_error_class_is_listed() -> None:
    defined = {
        obj
        for _, obj in inspect.getmembers(errors, inspect.isclass)
        if obj.__module__ == errors.__name__
        and obj is not SoftMPCError
        and not issubclass(obj, Warning)
    }
    assert defined == set(BUILTIN_OF)


@pytest.mark.parametrize(("error", "builtin"), BUILTIN_OF.items(), ids=lambda c: c.__name__)
def test_error_is_package_error_and_builtin(
    error: type[SoftMPCError], builtin: type[Exception]
) -> None:
    assert issubclass(error, SoftMPCError)
    assert issubclass(error, builtin)
    # Both the package base and the builtin catch it, with the message intact.
    with pytest.raises(SoftMPCError, match=r"^q must have shape \(2,\), got \(3,\)$"):
        raise error("q must have shape (2,), got (3,)")
    with pytest.raises(builtin, match=r"^q must have shape \(2,\), got \(3,\)$"):
        raise error("q must have shape (2,), got (3,)")


@pytest.mark.parametrize("error", BUILTIN_OF, ids=lambda c: c.__name__)
def test_error_listed_in_the_errors_module(error: type[SoftMPCError]) -> None:
    assert getattr(softmpc.errors, error.__name__) is error
    assert error.__name__ in softmpc.errors.__all__


def test_base_error_and_divergence_at_top_level() -> None:
    """The curated top level carries the base class and SimulationDiverged."""
    assert softmpc.SoftMPCError is SoftMPCError
    assert softmpc.SimulationDiverged is softmpc.errors.SimulationDiverged


def test_value_errors_are_not_type_errors() -> None:
    """A bad value is not reported as a wrong type, nor the other way round."""
    for error in (InvalidParameterError, ShapeError, NonFiniteError, ConfigError):
        assert not issubclass(error, TypeError)
    assert not issubclass(SoftMPCTypeError, ValueError)


def test_shape_error_from_the_api_is_caught_as_value_error() -> None:
    """Code written against the builtins (``except ValueError``) keeps working."""
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    with pytest.raises(ValueError, match=r"^q must have shape \(2,\), got \(3,\)$") as info:
        dyn.mass_matrix([0.1, 0.2, 0.3])
    assert type(info.value) is ShapeError
    with pytest.raises(TypeError, match=r"^arm must be a SoftArm, got str$") as tinfo:
        softmpc.CurvatureDynamics("paper")  # type: ignore[arg-type]
    assert type(tinfo.value) is SoftMPCTypeError
