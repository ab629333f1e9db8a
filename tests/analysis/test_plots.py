"""Figures: the data drawn is the data given, labels carry units, PNGs are written atomically."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from softmpc.analysis.plots import (
    PAPER_FIGURES,
    control_input_figure,
    controller_style,
    curvature_error_figure,
    curvature_figure,
    objective_figure,
    paper_figures,
    save_figure,
    tip_path_figure,
)
from softmpc.controllers import CONTROLLERS
from softmpc.errors import InvalidParameterError
from softmpc.sim.result import SimulationResult

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _result(
    rng: np.random.Generator, *, objective: bool, n: int = 2, samples: int = 51
) -> SimulationResult:
    t = np.linspace(0.0, 0.05, samples)
    q_ref = np.outer(np.minimum(t / 0.05, 1.0), np.linspace(0.35, 0.45, n))
    q = q_ref + 0.01 * rng.standard_normal(q_ref.shape)
    return SimulationResult(
        t=t,
        q=q,
        dq=np.gradient(q, t, axis=0),
        q_ref=q_ref,
        tau=0.01 * rng.standard_normal((samples, n)),
        tip=0.1 * rng.standard_normal((samples, 2)),
        tip_ref=0.1 * rng.standard_normal((samples, 2)),
        objective=rng.random(samples) if objective else None,
        controller_time=np.full(samples - 1, 1e-5),
        control_dt=1e-3,
        physics_dt=1e-4,
    )


@pytest.fixture
def runs(rng: np.random.Generator) -> dict[str, SimulationResult]:
    return {"mpc": _result(rng, objective=True), "pid": _result(rng, objective=False)}


def _lines(fig: Figure, panel: int = 0) -> dict[str, np.ndarray]:
    ax = fig.axes[panel]
    return {str(line.get_label()): np.asarray(line.get_ydata()) for line in ax.get_lines()}


def test_curvature_figure_draws_reference_and_runs(runs: dict[str, SimulationResult]) -> None:
    fig = curvature_figure(runs, 2, figure_number=5, scenario="ramp")
    lines = _lines(fig)
    np.testing.assert_allclose(lines["desired"], runs["mpc"].q_ref[:, 1], rtol=0, atol=0)
    np.testing.assert_allclose(lines["MPC"], runs["mpc"].q[:, 1], rtol=0, atol=0)
    np.testing.assert_allclose(lines["PID"], runs["pid"].q[:, 1], rtol=0, atol=0)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "time t [s]"
    assert ax.get_ylabel() == "curvature q2 [rad]"
    assert ax.get_title().startswith("Fig. 5 (reproduced): curvature of segment 2")
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["desired", "MPC", "PID"]


def test_error_and_input_figures_one_panel_per_segment(rng: np.random.Generator) -> None:
    runs = {"mpc": _result(rng, objective=True, n=3), "pid": _result(rng, objective=False, n=3)}
    err = curvature_error_figure(runs, figure_number=6)
    assert len(err.axes) == 3
    for i in range(3):
        np.testing.assert_allclose(
            _lines(err, i)["PID"], runs["pid"].q_ref[:, i] - runs["pid"].q[:, i], rtol=0, atol=0
        )
        assert err.axes[i].get_ylabel() == f"segment {i + 1}: q_d − q [rad]"
    assert err.get_suptitle().startswith("Fig. 6 (reproduced)")
    tau = control_input_figure(runs, figure_number=7)
    assert len(tau.axes) == 3
    np.testing.assert_allclose(_lines(tau, 2)["MPC"], runs["mpc"].tau[:, 2], rtol=0, atol=0)
    assert tau.axes[0].get_ylabel() == "segment 1: τ [N·m]"
    assert tau.axes[-1].get_xlabel() == "time t [s]"


def test_tip_path_in_millimetres(runs: dict[str, SimulationResult]) -> None:
    fig = tip_path_figure(runs, figure_number=9, marker=[0.002087, 0.141397], marker_label="t")
    ax = fig.axes[0]
    by_label = {str(line.get_label()): line for line in ax.get_lines()}
    np.testing.assert_allclose(by_label["MPC"].get_xdata(), runs["mpc"].tip[:, 0] * 1e3)
    np.testing.assert_allclose(by_label["desired"].get_ydata(), runs["mpc"].tip_ref[:, 1] * 1e3)
    np.testing.assert_allclose(by_label["t"].get_xydata(), [[2.087, 141.397]], rtol=1e-12)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("tip x [mm]", "tip y [mm]")


def test_objective_figure(runs: dict[str, SimulationResult]) -> None:
    fig = objective_figure(runs["mpc"], figure_number=8)
    np.testing.assert_allclose(_lines(fig)["MPC objective J"], runs["mpc"].objective)
    assert fig.axes[0].get_ylabel() == "objective J, eq. (16) [-]"
    assert fig.axes[0].get_yscale() == "log"  # rng.random() > 0 everywhere
    runs["mpc"].objective[3] = 0.0  # a zero cannot go on a log axis
    assert objective_figure(runs["mpc"]).axes[0].get_yscale() == "linear"
    with pytest.raises(InvalidParameterError, match=r"result\.objective is None"):
        objective_figure(runs["pid"])


def test_bad_inputs(runs: dict[str, SimulationResult]) -> None:
    with pytest.raises(InvalidParameterError, match=r"segment must be in 1\.\.2, got 3"):
        curvature_figure(runs, 3)
    with pytest.raises(InvalidParameterError, match="at least one run"):
        curvature_error_figure({})
    with pytest.raises(
        InvalidParameterError, match=r"objective_label must be one of \['mpc', 'pid'\]"
    ):
        paper_figures(runs, runs, objective_label="lqr")


def test_paper_figures_names_and_titles(runs: dict[str, SimulationResult]) -> None:
    figures = paper_figures(runs, runs, paper_target=[0.002, 0.141])
    assert list(figures) == [PAPER_FIGURES[k] for k in range(4, 12)]
    for number, name in PAPER_FIGURES.items():
        assert name.startswith(f"fig{number:02d}_")
        fig = figures[name]
        title = fig.get_suptitle() or fig.axes[0].get_title()
        assert title.startswith(f"Fig. {number} (reproduced)")
    assert "sine" in figures[PAPER_FIGURES[10]].axes[0].get_title()


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_save_figure_writes_png(tmp_path: Path, runs: dict[str, SimulationResult]) -> None:
    fig = curvature_figure(runs, 1)
    path = save_figure(fig, tmp_path / "sub" / "fig.png", dpi=50)
    assert path == tmp_path / "sub" / "fig.png"
    width, height = _png_size(path)
    assert (width, height) == (round(7.0 * 50), round(4.0 * 50))
    assert sorted(p.name for p in path.parent.iterdir()) == ["fig.png"]


def test_save_figure_failure_leaves_old_file(
    tmp_path: Path, runs: dict[str, SimulationResult], monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "fig.png"
    path.write_bytes(b"old")
    fig = curvature_figure(runs, 1)

    def broken(*args: object, **kwargs: object) -> None:
        Path(str(args[0])).write_bytes(b"half")
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        save_figure(fig, path)
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]


def test_plots_does_not_touch_pyplot(tmp_path: Path) -> None:
    code = "import sys, softmpc.analysis.plots; print('matplotlib.pyplot' in sys.modules)"
    # Outside the repository: `python -c` puts the working folder first on sys.path, and a
    # clone's softmpc/ has no compiled core after a non-editable install.
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
        cwd=tmp_path,
    )
    assert out.stdout.strip() == "False"


def test_zoom_insets(runs: dict[str, SimulationResult]) -> None:
    tau = control_input_figure(runs, zoom_start=0.2)
    (inset,) = tau.axes[0].child_axes
    t_end = float(runs["mpc"].t[-1])
    for line in inset.get_lines():
        assert float(np.min(line.get_xdata())) >= 0.2 * t_end
    np.testing.assert_allclose(inset.get_xlim(), (0.2 * t_end, t_end))
    assert control_input_figure(runs, zoom_start=0.0).axes[0].child_axes == []

    tip = tip_path_figure(runs, zoom_mm=0.5)
    (zoom,) = tip.axes[0].child_axes
    final = runs["mpc"].tip_ref[-1] * 1e3
    np.testing.assert_allclose(zoom.get_xlim(), (final[0] - 0.5, final[0] + 0.5))
    np.testing.assert_allclose(zoom.get_ylim(), (final[1] - 0.5, final[1] + 0.5))


def test_a_controller_is_drawn_as_its_registry_entry_says(
    runs: dict[str, SimulationResult],
) -> None:
    """Its colour and legend entry, found by its name, label or class name in any case."""
    for key in ("integral-mpc", "IntegralMPC", "integralmpc"):
        assert controller_style(key) == {"label": "IntegralMPC", "color": "tab:purple"}
    assert controller_style("mpc") == controller_style("AnalyticMPC") == controller_style("MPC")
    assert controller_style("mpc", "AnalyticMPC")["label"] == "AnalyticMPC"
    assert controller_style("my run") == {"label": "my run"}  # the colour cycle's next
    fig = curvature_figure({"pid": runs["pid"], "constrained-mpc": runs["mpc"]}, 1)
    colours = {str(line.get_label()): line.get_color() for line in fig.axes[0].get_lines()}
    assert colours["PID"] == CONTROLLERS["pid"].color
    assert colours["ConstrainedMPC"] == CONTROLLERS["constrained-mpc"].color
