"""What a sweep writes (softmpc.studies.sweep.summary, .table, .plots), from made-up rows."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc.errors import ConfigError
from softmpc.studies import sweep


def _rows(study: sweep.Study, rng: np.random.Generator) -> list[dict]:
    rows = []
    for p in study.points():
        row = {"index": p.index, "controller": p.controller, **dict(p.values)}
        row.update(status="ok", error="", warning="", err=float(rng.uniform()))
        rows.append(row)
    return rows


def test_summary_worst_case_and_quantiles_per_controller(rng):
    study = sweep.Study(grid=(("plant.mass_scale", (0.8, 0.9, 1.0, 1.1, 1.2, 1.3)),))
    rows = _rows(study, rng)
    rows[4].update(status="failed", error="SimulationDiverged: boom", err=None)
    summary = sweep.summarize(study, rows)
    for ctrl in ("mpc", "pid"):
        ok = [r for r in rows if r["controller"] == ctrl and r["status"] == "ok"]
        values = np.array([r["err"] for r in ok])
        s = summary["controllers"][ctrl]["metrics"]["err"]
        np.testing.assert_allclose(s["max"], values.max(), rtol=0, atol=0)
        np.testing.assert_allclose(s["p50"], np.median(values), rtol=1e-15)
        np.testing.assert_allclose(s["p90"], np.quantile(values, 0.9), rtol=1e-15)
        worst = ok[int(np.argmax(values))]
        assert s["worst_index"] == worst["index"]
        assert s["worst_parameters"] == {"plant.mass_scale": worst["plant.mass_scale"]}
    assert summary["controllers"]["mpc"]["n_failed"] == 1
    assert summary["controllers"]["mpc"]["failures"] == [
        {"index": 4, "error": "SimulationDiverged: boom"}
    ]
    assert "point 4 failed: SimulationDiverged: boom" in sweep.summary_markdown(summary)


def test_heatmap_over_an_axis_of_names_labels_its_cells(rng):
    study = sweep.Study(
        controllers=("pid",),
        grid=(("sim.integrator", ("dp5", "exprb43", "radau")), ("pid.kp", (2.0, 4.0))),
        heatmap_metric="err",
    )
    rows = _rows(study, rng)
    rows[1].update(status="failed", err=None)
    fig = sweep.plot_heatmap(study, rows, "err")
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["dp5", "exprb43", "radau"]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["2", "4"]
    np.testing.assert_allclose(ax.get_xticks(), [0.0, 1.0, 2.0], rtol=0, atol=0)
    cells = {t.get_text() for t in ax.texts}
    assert f"{rows[0]['err']:.3g}" in cells
    assert len(ax.texts) == len(rows) - 1  # the failed cell has no value, only its red x


def test_heatmap_needs_a_two_dimensional_grid(rng):
    study = sweep.Study(grid=(("plant.mass_scale", (0.8, 1.2)),))
    with pytest.raises(ConfigError, match="a heatmap needs a 2-D grid, the study has 1 axes"):
        sweep.plot_heatmap(study, _rows(study, rng), "err")
