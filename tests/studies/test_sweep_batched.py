"""Sweep tasks as batches (softmpc.studies.sweep.point.run_points, runner.chunk_size): a chunk
of points run together through simulate_batch gives each point the row run_point gives it,
failures included, serially and on a 2-worker cluster."""

from __future__ import annotations

import warnings
from typing import Any

import pytest
from sweep_studies import TINY, study

from softmpc.studies import sweep
from softmpc.studies.sweep import point as point_module

pytestmark = pytest.mark.usefixtures("no_leftover_processes")

MIXED = (
    TINY.replace(
        'controllers = ["mpc", "pid"]',
        'controllers = ["mpc", "pid", "computed-torque", "integral-mpc"]',
    )
    .replace(
        '"plant.stiffness_scale" = {start = 0.9, stop = 1.1, num = 2}',
        '"sim.physics_dt" = [2e-4, 1e-3]',
    )
    .replace("physics_dt = 2e-4\n", "")
    .replace("seed = 3", 'seed = 3\nintegrator = "dp5"')
)  # fmt: skip
"""Four controllers (three with a compiled law, integral-mpc without), DP5 at a step that
is stable (2e-4 s) and one that diverges (1e-3 s) on the lighter plant: compiled loops,
Python loops, loops that fail in the core and points that fail, in one chunk."""


def test_a_batched_chunk_gives_each_point_its_own_row() -> None:
    s = study(MIXED)
    points = s.points()
    batched = sweep.run_points(s, points, threads=2)
    single = [sweep.run_point(s, p) for p in points]
    assert batched == single
    statuses = [row["status"] for row in batched]
    assert "failed" in statuses  # both kinds are in the chunk
    assert "ok" in statuses
    failed = [row for row in batched if row["status"] == "failed"]
    assert all(row["error"].startswith("SimulationDiverged: ") for row in failed)


def test_a_point_that_cannot_be_built_fails_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    s = study()
    points = s.points()
    original = point_module.build_controller

    def build(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "pid" and kwargs["values"]["plant.mass_scale"] == 0.8:
            raise ValueError("no PID for the light plant")
        return original(name, *args, **kwargs)

    monkeypatch.setattr(point_module, "build_controller", build)
    batched = sweep.run_points(s, points)
    assert batched == [sweep.run_point(s, p) for p in points]
    failed = [row for row in batched if row["status"] == "failed"]
    assert len(failed) == 2
    assert {row["error"] for row in failed} == {"ValueError: no PID for the light plant"}


def test_a_chunk_that_warns_records_each_warning_in_its_points_row(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A warning raised inside the batched run cannot be told apart by point: the chunk then
    runs point by point, so each row says what its own point raised."""
    s = study()
    points = s.points()[:3]
    from softmpc.sim import batched_loop

    original = batched_loop.simulate_batch

    def warning_batch(*args: Any, **kwargs: Any) -> Any:
        warnings.warn("from the batch", UserWarning, stacklevel=1)
        return original(*args, **kwargs)

    reruns: list[int] = []
    run_point = point_module.run_point

    def counted(study: Any, point: Any) -> Any:
        reruns.append(point.index)
        return run_point(study, point)

    monkeypatch.setattr(batched_loop, "simulate_batch", warning_batch)
    monkeypatch.setattr(point_module, "run_point", counted)
    rows = sweep.run_points(s, points)
    assert reruns == [p.index for p in points]  # the chunk ran again, point by point
    monkeypatch.undo()
    assert rows == [sweep.run_point(s, p) for p in points]
    assert all(row["warning"] == "" for row in rows)  # the batch's warning is no point's


@pytest.mark.parametrize(
    ("points", "workers", "size"),
    [(40, 1, 16), (40, 2, 10), (8, 2, 2), (3, 2, 1), (1, 8, 1), (1000, 4, 16), (0, 2, 1)],
)
def test_chunk_size(points: int, workers: int, size: int) -> None:
    assert sweep.chunk_size(points, workers) == size


def test_serial_and_cluster_runs_of_batched_and_per_point_tasks_agree() -> None:
    s = study(MIXED)
    points = s.points()
    per_point = sorted(sweep.iter_rows(s, points, workers=0, batch=False), key=lambda r: r["index"])
    serial = list(sweep.iter_rows(s, points, workers=0))
    assert serial == per_point  # serial chunks come back in order
    cluster = sorted(sweep.iter_rows(s, points, workers=2), key=lambda r: r["index"])
    assert cluster == per_point
