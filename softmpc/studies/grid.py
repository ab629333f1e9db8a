"""The one timed run grid of the studies, and the runs one reproduction's studies share.

:func:`run_grid` runs one function over a list of cells (a scenario and a controller, a
case, a lag, ...), times each call, reports progress after each and may take a cell's
value from runs made before instead of running it; :class:`Grid` holds the values and
wall times by cell and nests them back into the studies' tables. :class:`ScenarioRuns`
holds the runs of :func:`~softmpc.studies.run.run_scenario` one reproduction made, by
their arguments, so a study asking for a run another study made gets that run.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from softmpc.errors import InvalidParameterError
from softmpc.sim.result import SimulationResult
from softmpc.studies.registry import Progress
from softmpc.studies.run import run_scenario

__all__ = ["Grid", "ScenarioRuns", "Timed", "nested", "run_grid"]

R = TypeVar("R")
Cell = tuple[Any, ...]


@dataclass(frozen=True)
class Timed(Generic[R]):
    """One cell's value and the wall time it took.

    Attributes:
        value: what the cell's run returned.
        wall_time: its wall time [s], or None when the value was taken from an earlier run.
    """

    value: R
    wall_time: float | None


def nested(cells: Mapping[Cell, Any], dicts: int | None = None) -> Any:
    """Values by cell as nested containers: ``{(a, b): x}`` -> ``{a: {b: x}}``.

    Args:
        cells: cell -> value, every cell of the same length, in table order.
        dicts: the outer levels that are dicts keyed by the cell's entries; the inner ones
            are lists in cell order (None: dicts at every level).

    Returns:
        The nested dicts and lists ({} for no cells).
    """

    def build(items: list[tuple[Cell, Any]], level: int) -> Any:
        if not items[0][0]:
            return items[0][1]
        groups: dict[Any, list[tuple[Cell, Any]]] = {}
        for cell, value in items:
            groups.setdefault(cell[0], []).append((cell[1:], value))
        inner = [build(group, level + 1) for group in groups.values()]
        return dict(zip(groups, inner, strict=True)) if dicts is None or level < dicts else inner

    return build(list(cells.items()), 0) if cells else {}


class Grid(dict[Cell, Timed[R]]):
    """The cells of one :func:`run_grid`, in run order: cell -> :class:`Timed` value."""

    def values_nested(self, dicts: int | None = None) -> Any:
        """The cells' values, :func:`nested`."""
        return nested({cell: timed.value for cell, timed in self.items()}, dicts)

    def wall_times_nested(self, dicts: int | None = None) -> Any:
        """The cells' wall times [s] (None: taken from an earlier run), :func:`nested`."""
        return nested({cell: timed.wall_time for cell, timed in self.items()}, dicts)


def run_grid(
    cells: Iterable[Cell],
    run: Callable[..., R],
    *,
    label: Callable[..., str],
    progress: Progress | None = None,
    known: Callable[..., R | None] | None = None,
) -> Grid[R]:
    """``run(*cell)`` for every cell, in order, each timed.

    Args:
        cells: the cells (tuples of a run's coordinates: ``("ramp", "mpc")``).
        run: makes one cell's value.
        label: ``label(*cell)``, what ``progress`` is called with after the cell.
        progress: called after each cell (None: not reported).
        known: ``known(*cell)``, the cell's value made earlier, or None to run it.

    Returns:
        The grid.

    Raises:
        InvalidParameterError: a cell given twice (before any run).
    """
    todo = list(cells)
    repeated = sorted({str(cell) for cell in todo if todo.count(cell) > 1})
    if repeated:  # before any run: the grid would keep one of the two
        raise InvalidParameterError(f"the cells of a run grid must differ, got twice: {repeated}")
    grid: Grid[R] = Grid()
    for cell in todo:
        earlier = None if known is None else known(*cell)
        if earlier is not None:
            grid[cell] = Timed(earlier, None)
        else:
            start = time.perf_counter()
            value = run(*cell)
            grid[cell] = Timed(value, time.perf_counter() - start)
        if progress is not None:
            progress(label(*cell))
    return grid


_SIGNATURE = inspect.signature(run_scenario)


def _hashable(value: Any) -> Hashable:
    """A key part for an argument: arrays and lists as (shape, values)."""
    if isinstance(value, (np.ndarray, list, tuple)):
        array = np.asarray(value, dtype=float)
        return (array.shape, tuple(array.ravel().tolist()))
    return value  # scalars, names, arms (frozen dataclasses)


class ScenarioRuns:
    """The runs of :func:`~softmpc.studies.run.run_scenario` one reproduction made, by their
    arguments (defaults filled in): asked for again, the same run, not run again.

    A run that raised is not kept: asked for again, it runs (and raises) again.
    """

    def __init__(self) -> None:
        self._runs: dict[Hashable, SimulationResult] = {}

    def __len__(self) -> int:
        return len(self._runs)

    @staticmethod
    def _key(scenario: str, controller: str, settings: Mapping[str, Any]) -> Hashable:
        bound = _SIGNATURE.bind(scenario, controller, **settings)
        bound.apply_defaults()
        return tuple((name, _hashable(value)) for name, value in bound.arguments.items())

    def known(self, scenario: str, controller: str, **settings: Any) -> SimulationResult | None:
        """The run with these arguments made earlier, or None."""
        return self._runs.get(self._key(scenario, controller, settings))

    def run(self, scenario: str, controller: str, **settings: Any) -> SimulationResult:
        """The run with these arguments: made earlier, or :func:`run_scenario` now (kept).

        Raises:
            SoftMPCError: what :func:`run_scenario` raises (the run is not kept).
        """
        key = self._key(scenario, controller, settings)
        if key not in self._runs:
            self._runs[key] = run_scenario(scenario, controller, **settings)
        return self._runs[key]

    def grid(
        self,
        cells: Iterable[Cell],
        spec: Callable[..., Mapping[str, Any]],
        *,
        label: Callable[..., str],
        progress: Progress | None = None,
    ) -> Grid[SimulationResult]:
        """:func:`run_grid` of :meth:`run`: a cell's run has the arguments ``spec(*cell)``
        (``scenario``, ``controller`` and the other keywords of :func:`run_scenario`); one
        made earlier is taken (its wall time None)."""
        return run_grid(
            cells,
            lambda *cell: self.run(**spec(*cell)),
            label=label,
            progress=progress,
            known=lambda *cell: self.known(**spec(*cell)),
        )
