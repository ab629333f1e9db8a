"""Validation of user input, shared by every public entry point.

One function per kind of check, each raising the package's own error with a message that
names the quantity, the expected and the actual value; :func:`check_allocation` refuses an
input whose size would need more memory than the machine has (before allocating it).
"""

from __future__ import annotations

import difflib
import ipaddress
import math
import numbers
import os
from collections.abc import Iterable, Mapping

import numpy as np
import numpy.typing as npt

from softmpc.errors import (
    ConfigError,
    InvalidParameterError,
    NonFiniteError,
    ShapeError,
    SoftMPCTypeError,
)


def as_array(value: npt.ArrayLike, name: str) -> np.ndarray:
    """Return ``value`` as a new float64 array of any shape (no finiteness check).

    Raises:
        SoftMPCTypeError: the value is not numeric (e.g. a string, or a ragged sequence).
    """
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SoftMPCTypeError(
            f"{name} must be numeric, got {type(value).__name__} {value!r}"
        ) from exc


def as_vector(value: npt.ArrayLike, name: str, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite float vector, optionally of a given length.

    Args:
        value: the input; a scalar is accepted only when ``size`` is 1.
        name: the quantity's name, used in error messages.
        size: the required length, or None for any length.

    Returns:
        A new float64 array of shape (size,).

    Raises:
        SoftMPCTypeError: the value is not numeric.
        ShapeError: the value is not a vector of the required length.
        NonFiniteError: the value contains NaN or infinity.
    """
    arr = as_array(value, name)
    if size == 1 and arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        expected = f"({size},)" if size is not None else "(n,)"
        raise ShapeError(f"{name} must have shape {expected}, got {arr.shape}")
    # The method, not np.all(...): half the cost on the tiny vectors of every dynamics call.
    if not np.isfinite(arr).all():
        raise NonFiniteError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def as_vectors(values: tuple[npt.ArrayLike, ...], names: tuple[str, ...], size: int) -> np.ndarray:
    """Several inputs of shape (size,) validated as one (k, size) array: one NumPy call and
    one finiteness check on the fast path; on any doubt :func:`as_vector` per input, for its
    exact message (and its scalar rule for size 1)."""
    try:
        stacked = np.array(values, dtype=float)
    except (TypeError, ValueError):
        stacked = None
    if stacked is not None and stacked.shape == (len(values), size):
        flat = stacked.ravel()
        # the sum of squares is finite only when every entry is (an overflow above ~1e154
        # is finite too: it takes the per-input path, which accepts it)
        if math.isfinite(float(flat @ flat)):
            return stacked
    return np.array([as_vector(v, name, size) for v, name in zip(values, names, strict=True)])


def positive_vector(
    value: npt.ArrayLike, name: str, size: int | None = None, unit: str = ""
) -> np.ndarray:
    """Return ``value`` as a finite vector of at least one entry, every entry > 0.

    Raises:
        SoftMPCTypeError, ShapeError, NonFiniteError: as :func:`as_vector`.
        InvalidParameterError: the vector is empty or an entry is <= 0.
    """
    arr = as_vector(value, name, size)
    if arr.shape[0] == 0:
        raise ShapeError(f"{name} must hold at least one value, got shape (0,)")
    if np.any(arr <= 0.0):
        raise InvalidParameterError(f"{name} must be > 0{_unit(unit)}, got {arr.tolist()}")
    return arr


def as_matrix(value: npt.ArrayLike, name: str, shape: tuple[int, int]) -> np.ndarray:
    """Return ``value`` as a finite float matrix of the given shape.

    Raises:
        SoftMPCTypeError, ShapeError, NonFiniteError: as :func:`as_vector`.
    """
    arr = as_array(value, name)
    if arr.shape != shape:
        raise ShapeError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def as_real(value: object, name: str) -> float:
    """Return ``value`` as a finite Python float.

    Raises:
        SoftMPCTypeError: the value is not a real number (strings such as ``"67 mm"`` too).
        NonFiniteError: the value is NaN or infinite.
    """
    if type(value) is float:  # the common case, without the ABC check (the control loop)
        if not math.isfinite(value):
            raise NonFiniteError(f"{name} must be finite, got {value}")
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        if isinstance(value, np.ndarray) and value.shape == ():
            value = value.item()
        else:
            raise SoftMPCTypeError(
                f"{name} must be a real number in SI units, got {type(value).__name__} {value!r}"
            )
    x = float(value)  # numbers.Real, checked above
    if not math.isfinite(x):
        raise NonFiniteError(f"{name} must be finite, got {x}")
    return x


def positive(value: object, name: str, unit: str = "") -> float:
    """Return ``value`` as a float, requiring it to be finite and > 0."""
    x = as_real(value, name)
    if x <= 0.0:
        raise InvalidParameterError(f"{name} must be > 0{_unit(unit)}, got {x}")
    return x


def non_negative(value: object, name: str, unit: str = "") -> float:
    """Return ``value`` as a float, requiring it to be finite and >= 0."""
    x = as_real(value, name)
    if x < 0.0:
        raise InvalidParameterError(f"{name} must be >= 0{_unit(unit)}, got {x}")
    return x


def _integer(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise SoftMPCTypeError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if int(value) < minimum:
        raise InvalidParameterError(f"{name} must be an integer >= {minimum}, got {value}")
    return int(value)


def positive_int(value: object, name: str) -> int:
    """Return ``value`` as an int, requiring it to be an integer >= 1."""
    return _integer(value, name, 1)


def non_negative_int(value: object, name: str) -> int:
    """Return ``value`` as an int, requiring it to be an integer >= 0 (e.g. a seed)."""
    return _integer(value, name, 0)


def did_you_mean(name: object, options: Iterable[str], n: int = 1) -> str:
    """The hint for a misspelt name: ``"; did you mean 'mass'?"``, or "" without a close match.

    Args:
        name: the name that was given.
        options: the valid names.
        n: at most this many suggestions (joined with "or").
    """
    close = difflib.get_close_matches(str(name), list(options), n=n)
    return f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""


def unknown_name(what: str, name: object, options: Iterable[str]) -> str:
    """The message for a name that is not one of ``options``, with up to three close matches.

    Returns:
        ``unknown parameter 'plant.mas_scale'; did you mean 'plant.mass_scale'? (known:
        ...)``, the known names sorted.
    """
    known = sorted(options)
    return f"unknown {what} {name!r}{did_you_mean(name, known, n=3)} (known: {', '.join(known)})"


def check_keys(table: Mapping[str, object], valid: tuple[str, ...], where: str) -> None:
    """Refuse a key of a configuration table that is not one of ``valid``.

    Args:
        table: the table read from a file (TOML).
        valid: the keys it may have, in the order the message lists them.
        where: prefix of the key in the message (``"segments[1]."``, ``""`` at the top).

    Raises:
        ConfigError: ``unknown key 'segments[1].mas'; did you mean 'mass'? (valid keys:
            ...)``.
    """
    for key in table:
        if key not in valid:
            raise ConfigError(
                f"unknown key '{where}{key}'{did_you_mean(key, valid)} "
                f"(valid keys: {', '.join(valid)})"
            )


def _unit(unit: str) -> str:
    return f" [{unit}]" if unit else ""


MEMORY_FRACTION = 0.5
"""An allocation made for one input may use at most this fraction of the available memory."""


def available_memory() -> int | None:
    """The memory available to new allocations [bytes] (Linux MemAvailable), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def format_size(nbytes: float) -> str:
    """A size in bytes as text with a binary unit: ``"1.24 TiB"``."""
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if nbytes < 1024.0:
            return f"{nbytes:.3g} {unit}"
        nbytes /= 1024.0
    return f"{nbytes:.3g} EiB"


def check_allocation(nbytes: float, what: str, remedy: str) -> None:
    """Refuse an allocation of ``nbytes`` that would not fit in memory.

    Args:
        nbytes: the estimated size [bytes].
        what: what needs it, as the message's subject (``"the dynamics of a 200-segment
            arm"``).
        remedy: the sentence that says how to need less.

    Raises:
        InvalidParameterError: ``nbytes`` exceeds :data:`MEMORY_FRACTION` of the available
            memory (the message gives both sizes and the remedy).
    """
    available = available_memory()
    if available is not None and nbytes > MEMORY_FRACTION * available:
        raise InvalidParameterError(
            f"{what} would need {format_size(nbytes)} but {format_size(available)} of memory "
            f"is available (at most {MEMORY_FRACTION:.0%} of it may be used). {remedy}"
        )


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (127.0.0.0/8, ::1) or ``localhost``: what a
    server or device may use without being allowed remote peers explicitly."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"
