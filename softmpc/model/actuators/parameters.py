"""Per-segment actuator parameters: a scalar for every segment, or one value per segment.

An actuator's parameter is given once (a scalar, broadcast to every segment) or per
segment (a sequence). Before the actuator is sized for an arm (``n = 0``) a scalar stays a
float and a sequence a tuple; once sized (``n >= 1``) every parameter is a tuple of ``n``
floats, which :func:`segment_array` turns into the array the actuator's methods use.
"""

from __future__ import annotations

import numpy as np

from softmpc._validation import as_real, as_vector
from softmpc.errors import InvalidParameterError, ShapeError

__all__ = ["SegmentValue", "segment_array", "segment_count", "segment_parameter"]

SegmentValue = float | tuple[float, ...]
"""A parameter for every segment (float) or per segment (tuple)."""


def segment_parameter(
    value: object,
    name: str,
    n: int,
    unit: str,
    *,
    minimum: float | None = None,
    strict: bool = False,
) -> SegmentValue:
    """``value`` checked and, for a sized actuator (``n >= 1``), broadcast to ``n`` segments.

    Args:
        value: a real number or a sequence of real numbers.
        name: the field's name, used in error messages.
        n: the number of segments (0: not yet sized; a sequence keeps its length).
        unit: the field's unit, used in error messages.
        minimum: the smallest allowed value (None: any finite value).
        strict: whether the value must be strictly above ``minimum``.

    Returns:
        A float (unsized scalar) or a tuple of floats (a sequence, or sized).

    Raises:
        SoftMPCTypeError: the value is not numeric (a string with units too).
        NonFiniteError: an entry is NaN or infinite.
        ShapeError: a sequence whose length is not ``n`` (or that is empty).
        InvalidParameterError: an entry below ``minimum`` (or equal to it when ``strict``).
    """
    sequence = isinstance(value, (list, tuple)) or (
        isinstance(value, np.ndarray) and value.ndim > 0
    )
    scalar = not sequence
    arr = as_vector(value, name) if sequence else np.array([as_real(value, name)])  # type: ignore[arg-type]
    if not scalar and (arr.shape[0] == 0 or (n >= 1 and arr.shape[0] != n)):
        expected = f"{n} (one per segment)" if n >= 1 else "at least one"
        raise ShapeError(f"{name} must hold {expected} values, got {arr.shape[0]}")
    if minimum is not None:
        bad = arr <= minimum if strict else arr < minimum
        if bad.any():
            sign = ">" if strict else ">="
            shown = arr[0] if scalar else arr.tolist()
            raise InvalidParameterError(f"{name} must be {sign} {minimum:g} [{unit}], got {shown}")
    if scalar:
        return float(arr[0]) if n == 0 else (float(arr[0]),) * n
    return tuple(float(v) for v in arr)


def segment_array(value: SegmentValue) -> np.ndarray:
    """The parameter as a float array: shape () for an unsized scalar, else (n,)."""
    return np.array(value, dtype=float)


def segment_count(n: object, minimum: int) -> int:
    """``n`` as a number of segments, an integer >= ``minimum`` (0: not yet sized).

    Raises:
        InvalidParameterError: not an integer, or below ``minimum``.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < minimum:
        raise InvalidParameterError(f"n must be an integer >= {minimum} (segments), got {n!r}")
    return n
