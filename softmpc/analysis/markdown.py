"""The studies' Markdown: one number formatter and the lines of a table.

:func:`number` writes the numbers of every table of ``metrics.md`` (the paper's, the
extended comparison's, the actuation and NonlinearMPC studies'), in one of three
notations; :func:`table` writes a table's header, separator and rows.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any, Literal

from softmpc.errors import InvalidParameterError

__all__ = ["Notation", "number", "table"]

Notation = Literal["auto", "fixed", "significant"]
"""How :func:`number` writes a number:

* ``"auto"``: ``digits`` decimals from 0.001 up to 10⁴ (and for 0), else ``digits``
  significant digits in exponent form (``1.23e-05``, ``2.50e+04``);
* ``"fixed"``: ``digits`` decimals;
* ``"significant"``: ``digits`` significant digits (Python's ``g``; 6 is ``f"{x:g}"``).
"""

_AUTO_FIXED = (1e-3, 1e4)
"""The magnitudes [low, high) that ``"auto"`` writes with ``digits`` decimals."""


def number(value: Any, notation: Notation = "auto", digits: int = 3) -> str:
    """A number (or a sequence of them, joined by ", ") as text for a table.

    Args:
        value: a real number, None (written ``n/a``) or a sequence of them.
        notation: see :data:`Notation`.
        digits: decimals (``auto``, ``fixed``) or significant digits (``significant``),
            >= 0 (>= 1 for ``significant`` and ``auto``).

    Returns:
        The text; NaN and infinities as ``nan``, ``inf``, ``-inf``.

    Raises:
        InvalidParameterError: an unknown notation.
    """
    if value is None:
        return "n/a"
    if isinstance(value, (list, tuple)):
        return ", ".join(number(v, notation, digits) for v in value)
    x = float(value)
    if not math.isfinite(x):
        return str(x)
    if notation == "fixed":
        return f"{x:.{digits}f}"
    if notation == "significant":
        return f"{x:.{digits}g}"
    if notation != "auto":
        raise InvalidParameterError(
            f"notation must be one of 'auto', 'fixed', 'significant', got {notation!r}"
        )
    low, high = _AUTO_FIXED
    if x == 0.0 or low <= abs(x) < high:
        return f"{x:.{digits}f}"
    return f"{x:.{digits - 1}e}"


def _row(cells: Sequence[str]) -> str:
    """``| a | b |``; an empty cell is ``| |``."""
    return "|" + "|".join(f" {cell} " if cell else " " for cell in cells) + "|"


def table(
    header: Sequence[str], rows: Iterable[Sequence[str]], align: str | None = None
) -> list[str]:
    """The lines of a Markdown table: the header, the separator, one line per row.

    Args:
        header: the column titles.
        rows: the cells of each row, as text (:func:`number`), as many as ``header``.
        align: one letter per column, ``l`` (left, ``---``) or ``r`` (right, ``---:``);
            None: every column left.

    Raises:
        InvalidParameterError: ``align`` or a row of another length than ``header``, or
            a letter other than ``l`` and ``r``.
    """
    spec = "l" * len(header) if align is None else align
    if len(spec) != len(header) or set(spec) - {"l", "r"}:
        raise InvalidParameterError(
            f"align must be {len(header)} letters l or r, one per column, got {align!r}"
        )
    lines = [_row(header), "|" + "".join("---|" if a == "l" else "---:|" for a in spec)]
    for cells in rows:
        if len(cells) != len(header):
            raise InvalidParameterError(
                f"a table row must have {len(header)} cells, got {len(cells)}: {list(cells)}"
            )
        lines.append(_row(cells))
    return lines
