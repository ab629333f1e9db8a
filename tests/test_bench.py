"""softmpc bench: it runs on tiny settings and writes valid JSON (no timing assertions)."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from softmpc import PAPER_ARM, CurvatureDynamics
from softmpc.bench import runner as bench_module
from softmpc.bench.runner import (
    TARGETS,
    BenchSettings,
    format_table,
    run_benchmarks,
    settings_for,
    time_call,
    time_steps,
    write_json,
)
from softmpc.bench.sympy_baseline import SympyDynamics
from softmpc.cli import main
from softmpc.errors import InvalidParameterError, MissingDependencyError

TINY = BenchSettings(
    repeats=2,
    min_loop_time=1e-4,
    controller_steps=5,
    scenario_time=0.01,
    scenario_repeats=1,
    accuracy_time=0.005,
)


@pytest.fixture(scope="module")
def results() -> dict[str, Any]:
    return run_benchmarks(TINY)


def test_time_call_measures_a_known_sleep() -> None:
    timing = time_call(lambda: time.sleep(2e-3), repeats=3, min_loop_time=1e-3)
    assert timing["loop"] == 1  # one call already takes the minimum loop time
    assert timing["repeats"] == 3
    # A sleep lasts at least as long as asked (upper bound: none, the machine is shared).
    assert timing["min_s"] >= 2e-3
    assert timing["median_s"] >= timing["min_s"]


def test_time_call_grows_the_loop_for_fast_calls() -> None:
    calls = []
    timing = time_call(lambda: calls.append(1), repeats=2, min_loop_time=1e-3)
    assert timing["loop"] > 1
    assert len(calls) >= 1 + 2 * timing["loop"]  # warm-up, loop sizing, then the repeats


def test_time_steps_counts_and_orders_percentiles() -> None:
    seen: list[int] = []
    timing = time_steps(seen.append, 50)
    assert seen == [0, *range(50)]  # warm-up call, then k = 0..49
    assert timing["count"] == 50
    assert timing["p99_s"] >= timing["median_s"] > 0.0


def test_time_call_rejects_bad_settings() -> None:
    with pytest.raises(InvalidParameterError, match="repeats must be an integer >= 1, got 0"):
        time_call(lambda: None, repeats=0)
    with pytest.raises(InvalidParameterError, match="min_loop_time must be > 0"):
        time_call(lambda: None, min_loop_time=0.0)


def test_bench_result_has_every_part(results: dict[str, Any]) -> None:
    assert set(results) >= {
        "machine",
        "settings",
        "pinocchio",
        "dynamics",
        "dp5_period",
        "controllers",
        "scenario",
        "scenario_exprb43",
        "numpy_path",
        "baseline",
        "targets",
        "total_wall_s",
    }
    assert "sweep" not in results  # opt-in
    assert set(results["dynamics"]) == {"2", "4", "8"}
    for calls in results["dynamics"].values():
        assert set(calls) == {"forward", "mass_matrix", "bias"}
        assert all(c["median_s"] > 0.0 for c in calls.values())
    assert results["controllers"]["mpc"]["count"] == TINY.controller_steps
    scenario = results["scenario"]
    assert scenario["t_final_s"] == TINY.scenario_time
    np.testing.assert_allclose(
        scenario["real_time_factor"], TINY.scenario_time / scenario["wall_s"], rtol=1e-12
    )
    # The default step of simulate() divides the 1 ms control period.
    steps = 1e-3 / scenario["physics_dt_s"]
    np.testing.assert_allclose(steps, round(steps), rtol=1e-9)
    assert 0.0 <= scenario["tip_distance_to_4x_finer_m"] < 1e-6
    exponential = results["scenario_exprb43"]
    assert exponential["integrator"] == "exprb43"
    assert exponential["physics_dt_s"] == pytest.approx(1e-3)  # coarsest substep: the period
    assert 0.0 <= exponential["tip_distance_to_4x_finer_m"] < 1e-6
    period = results["dp5_period"]
    assert period["substeps"] * scenario["physics_dt_s"] == pytest.approx(1e-3)
    assert period["evaluations"] == 6 * period["substeps"]
    assert period["per_evaluation_s"] * period["evaluations"] == pytest.approx(period["median_s"])
    before = results["numpy_path"]
    assert before["forward"]["median_s"] > 0.0
    assert before["scenario"]["compiled"] is False
    assert scenario["compiled"] is True
    assert before["scenario"]["physics_dt_s"] == scenario["physics_dt_s"]  # the same run
    assert results["machine"]["nproc"] >= 1


def test_targets_are_checked_from_the_figures(results: dict[str, Any]) -> None:
    targets = {t["name"]: t for t in results["targets"]}
    assert len(targets) == len(TARGETS) == 8
    ratio = targets["forward / bare Pinocchio calls"]
    np.testing.assert_allclose(
        ratio["value"],
        results["dynamics"]["2"]["forward"]["median_s"] / results["pinocchio"]["median_s"],
        rtol=1e-12,
    )
    assert ratio["met"] == (ratio["value"] <= 3.0)
    rtf = targets["3 s MPC ramp, real-time factor"]
    assert rtf["met"] == (rtf["value"] >= 10.0)
    sympy = targets["SymPy closed form / softmpc, forward"]
    np.testing.assert_allclose(sympy["value"], results["baseline"]["sympy_over_softmpc"])


def test_target_met_and_missed_on_synthetic_figures(results: dict[str, Any]) -> None:
    fake = json.loads(json.dumps(results))
    fake["pinocchio"]["median_s"] = 1e-6
    fake["dynamics"]["2"]["forward"]["median_s"] = 2.5e-6
    first = TARGETS[0].check(fake)
    assert first["met"]
    assert first["value"] == pytest.approx(2.5)
    fake["dynamics"]["2"]["forward"]["median_s"] = 3.5e-6
    assert not TARGETS[0].check(fake)["met"]


def test_json_is_valid_and_round_trips(results: dict[str, Any], tmp_path: Path) -> None:
    path = write_json(results, tmp_path / "bench.json")
    loaded = json.loads(path.read_text(encoding="utf-8"))
    assert loaded["targets"] == results["targets"]
    assert loaded["scenario"]["physics_dt_s"] == results["scenario"]["physics_dt_s"]
    assert not list(tmp_path.glob(".*partial*"))  # the staging file was renamed


def test_table_shows_every_figure_and_target(results: dict[str, Any]) -> None:
    table = format_table(results)
    labels = ("Pinocchio crba + rnea", "forward, 8 segments", "AnalyticMPC step", "SymPy")
    for label in (*labels, "backend='numpy'", "DP5 control period"):
        assert label in table
    for target in results["targets"]:
        assert target["name"] in table
    assert table.count("| met |") + table.count("| MISSED |") == len(TARGETS)
    # TINY is a short run: the table says the targets are measured by the full bench only.
    assert f"the ramp over {TINY.scenario_time:g} s, not the paper's 3 s" in table


def test_sympy_baseline_equals_softmpc(rng: np.random.Generator) -> None:
    sym, dyn = SympyDynamics(PAPER_ARM), CurvatureDynamics(PAPER_ARM)
    for _ in range(5):
        # Away from q_i = 0, where the closed form divides by zero.
        q = rng.uniform(0.3, 1.5, 2) * rng.choice([-1.0, 1.0], 2)
        dq, tau = rng.uniform(-3.0, 3.0, 2), rng.uniform(-0.05, 0.05, 2)
        M_s, h_s = sym.mass_matrix_and_bias(q, dq)
        M, h = dyn.mass_matrix_and_bias(q, dq)
        np.testing.assert_allclose(M_s, M, rtol=1e-10, atol=1e-14 * np.abs(M).max())
        np.testing.assert_allclose(h_s, h, rtol=1e-10, atol=1e-14 * np.abs(h).max())
        np.testing.assert_allclose(sym.forward(q, dq, tau), dyn.forward(q, dq, tau), rtol=1e-9)


def test_sympy_missing_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "sympy", None)  # import sympy now raises ImportError
    with pytest.raises(MissingDependencyError, match="pip install sympy"):
        SympyDynamics(PAPER_ARM)


def test_settings_for_cli_options() -> None:
    assert settings_for() == BenchSettings()
    quick = settings_for(quick=True, repeats=4, sweep=True)
    assert quick.repeats == 4
    assert quick.sweep
    assert quick.scenario_time < 3.0
    with pytest.raises(InvalidParameterError, match="repeats must be an integer >= 1"):
        settings_for(repeats=0)


def test_cli_bench_prints_table_and_writes_json(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    chosen: list[dict[str, Any]] = []

    def tiny(quick: bool = False, repeats: int | None = None, sweep: bool = False) -> Any:
        chosen.append({"quick": quick, "repeats": repeats, "sweep": sweep})
        return TINY

    monkeypatch.setattr(bench_module, "settings_for", tiny)
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--repeats", "2", "--out", str(out)]) == 0
    assert chosen == [{"quick": True, "repeats": 2, "sweep": False}]
    captured = capsys.readouterr()
    assert "| target | measured | limit |" in captured.out
    assert f"wrote {out}" in captured.out
    assert "measuring scenario" in captured.err
    data = json.loads(out.read_text(encoding="utf-8"))
    assert all(math.isfinite(t["value"]) for t in data["targets"])


def test_cli_bench_rejects_bad_repeats(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--repeats", "0"]) == 2
    assert "repeats must be an integer >= 1, got 0" in capsys.readouterr().err
