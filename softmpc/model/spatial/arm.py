"""The coordinates of an arm of spatial constant-curvature segments and their valid range.

A spatial segment bends in any direction: its coordinates are its bending vector
b = (bx, by) [rad] and, when it elongates, its elongation e [-] (arc length L (1 + e)).
θ = |b| is the bending angle; the segment bends towards (cos φ, sin φ, 0), φ = atan2(by, bx),
in its base frame, whose +z is the backbone's tangent. The arm's q stacks the segments'
coordinates, base to tip: (bx1, by1[, e1], bx2, by2[, e2], ...). The world frame is the
first segment's base frame; gravity is given in it. The parameters are the arm's
:class:`~softmpc.model.arm.Segment` fields (``spatial=True``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_vector
from softmpc.errors import InvalidParameterError, SoftMPCTypeError
from softmpc.model.arm import SoftArm

__all__ = [
    "MAX_BENDING",
    "check_configuration",
    "coordinate_columns",
    "first_invalid",
    "range_check",
    "require_spatial",
    "segment_coordinates",
    "spread",
]

MAX_BENDING = 2.0 * math.pi
"""Every segment's bending angle θ = |b| must stay below this [rad].

At θ = 2π the arc closes into a circle (its chord has zero length) and the Y-Z-X joint
angles of the rigid chain (:mod:`softmpc.model.spatial.chain`) are singular; below it they
are smooth. States at or beyond it are refused.
"""


def require_spatial(arm: object) -> SoftArm:
    """``arm`` itself if it is a :class:`~softmpc.model.arm.SoftArm` of spatial segments.

    Raises:
        SoftMPCTypeError: ``arm`` is not a SoftArm.
        InvalidParameterError: its segments are planar.
    """
    if not isinstance(arm, SoftArm):
        raise SoftMPCTypeError(f"arm must be a SoftArm, got {type(arm).__name__}")
    if not arm.is_spatial:
        raise InvalidParameterError(
            f"arm must have spatial segments (Segment(..., spatial=True)), got "
            f"{arm.n_segments} planar segment(s)"
        )
    return arm


def coordinate_columns(arm: SoftArm) -> np.ndarray:
    """Where each segment's (bx, by, e) sit in q, shape (n_segments, 3), −1 for no e."""
    columns = np.full((arm.n_segments, 3), -1, dtype=int)
    start = 0
    for i, seg in enumerate(arm.segments):
        columns[i, : seg.n_coordinates] = np.arange(start, start + seg.n_coordinates)
        start += seg.n_coordinates
    return columns


def check_configuration(arm: SoftArm, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
    """q checked: a finite vector of the spatial arm's size within the valid range.

    Args:
        arm: a spatial arm.
        q: its coordinates, shape (n_coordinates,), [rad] on b, [-] on e.
        name: the quantity's name in error messages.

    Returns:
        q as a new float array, shape (n_coordinates,).

    Raises:
        ShapeError, NonFiniteError, SoftMPCTypeError: q is not a finite vector of
            the arm's size.
        InvalidParameterError: a bending angle |b| >= 2π (:data:`MAX_BENDING`) or an
            elongation e <= −1 (a length that is not positive).
    """
    qv = as_vector(q, name, arm.n_coordinates)
    range_check(arm)(qv, name)
    return qv


def range_check(arm: SoftArm) -> Callable[[np.ndarray, str], None]:
    """The check of :func:`check_configuration`'s valid range for vectors that are already
    finite and of the arm's size, its columns of b and e found once (the coordinate layout
    builds it once per arm and runs it on every q the model takes).

    Returns:
        ``check(q, name)``, which raises InvalidParameterError as
        :func:`check_configuration` does.
    """
    columns = coordinate_columns(arm)
    bx, by = columns[:, 0], columns[:, 1]
    e = columns[columns[:, 2] >= 0, 2]

    def check(q: np.ndarray, name: str) -> None:
        values = q.tolist()
        if max(values) < 1.0 and min(values) > -1.0:  # every |b| < √2 < 2π, every e > −1
            return
        if np.hypot(q[bx], q[by]).max() < MAX_BENDING and (not e.size or q[e].min() > -1.0):
            return
        _refuse(q, columns, name)

    return check


def _refuse(qv: np.ndarray, columns: np.ndarray, name: str) -> None:
    """Raise for the first segment of qv outside the valid range (:func:`check_configuration`)."""
    rows = spread(qv, columns)
    theta = np.hypot(rows[:, 0], rows[:, 1])
    for i in np.flatnonzero(theta >= MAX_BENDING):
        raise InvalidParameterError(
            f"bending angle |b| of segment {i + 1} must be < 2π = {MAX_BENDING:.6f} [rad], "
            f"got {theta[i]:.6g} (b = {rows[i, :2].tolist()}, in {name} = {qv.tolist()})"
        )
    for i in np.flatnonzero(rows[:, 2] <= -1.0):
        raise InvalidParameterError(
            f"elongation e of segment {i + 1} must be > −1 (length L (1 + e) > 0), got "
            f"{rows[i, 2]:.6g} (in {name} = {qv.tolist()})"
        )


def first_invalid(arm: SoftArm, rows: np.ndarray) -> tuple[int, str] | None:
    """The first of many configurations outside the valid range, and why.

    Args:
        arm: a spatial arm.
        rows: configurations, shape (N, n_coordinates) (finite).

    Returns:
        (its row, the reason) or None when every row is valid (|b| < 2π, e > −1).
    """
    columns = coordinate_columns(arm)
    padded = np.column_stack((rows, np.zeros(rows.shape[0])))
    per_segment = padded[:, columns]  # (N, n_segments, 3)
    theta = np.hypot(per_segment[..., 0], per_segment[..., 1])
    bad = (theta >= MAX_BENDING) | (per_segment[..., 2] <= -1.0)
    if not bad.any():
        return None
    row, segment = np.argwhere(bad)[0]
    if theta[row, segment] >= MAX_BENDING:
        why = f"segment {segment + 1}'s bending angle |b| = {theta[row, segment]:.6g} rad >= 2π"
    else:
        why = f"segment {segment + 1}'s elongation e = {per_segment[row, segment, 2]:.6g} <= −1"
    return int(row), why


def segment_coordinates(arm: SoftArm, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
    """q checked (:func:`check_configuration`) and laid out per segment as rows
    (bx, by, e), e = 0 where a segment has none.

    Returns:
        Shape (n_segments, 3).
    """
    return spread(check_configuration(arm, q, name), coordinate_columns(arm))


def spread(values: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """A vector over q laid out as rows (bx, by, e) per segment, 0 where a column is −1.

    Args:
        values: shape (n_coordinates,) (q, q̇, ...).
        columns: :func:`coordinate_columns`.

    Returns:
        Shape (n_segments, 3).
    """
    padded = np.append(values, 0.0)  # column −1 reads the appended 0
    result: np.ndarray = padded[columns]
    return result
