"""softmpc bench: one real ``softmpc bench --quick`` run, its JSON and its table; the timing
helpers, the targets and the SymPy baseline (no assertion on how fast anything is)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from softmpc import PAPER_ARM, CurvatureDynamics, load_arm
from softmpc.bench import (
    TARGETS,
    BenchSettings,
    Target,
    format_table,
    settings_for,
    time_call,
    time_runs,
    time_steps,
    write_json,
)
from softmpc.bench.nmpc import STIFF_CASE, STIFF_VELOCITY_WEIGHT
from softmpc.bench.runner import PARTS
from softmpc.bench.scenarios import REFINEMENT
from softmpc.bench.spatial import ELONGATING_ARM, SPATIAL_PAPER_ARM, SpatialRamp
from softmpc.bench.sympy_baseline import SympyDynamics
from softmpc.cli import main
from softmpc.controllers.nonlinear_mpc.settings import VELOCITY_WEIGHT
from softmpc.errors import InvalidParameterError, MissingDependencyError
from softmpc.references import paper_ramp
from softmpc.sim.integrators.dp5 import default_physics_step
from softmpc.sim.integrators.selection import DEFAULT_INTEGRATOR

QUICK = BenchSettings.quick()


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """``softmpc bench --quick --out FILE`` once: its stdout, stderr and the JSON it wrote.

    In a subprocess with one BLAS thread: the NumPy backend's exprb43 is mostly small
    ``scipy.linalg.expm`` calls, which OpenBLAS's threads slow down several times over
    when the other core is busy (docs/performance.md); the figures are not asserted.
    """
    folder = tmp_path_factory.mktemp("bench")
    path = folder / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "softmpc", "bench", "--quick", "--out", str(path)],
        capture_output=True,
        text=True,
        timeout=110,
        check=False,
        cwd=folder,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    return {
        "stdout": proc.stdout,
        "stderr": proc.stderr,
        "path": path,
        "results": json.loads(path.read_text(encoding="utf-8")),
    }


@pytest.fixture
def results(quick_run: dict[str, Any]) -> dict[str, Any]:
    return quick_run["results"]


def _numbers(tree: object, path: str = "") -> Iterator[tuple[str, float]]:
    """Every number in a JSON tree, with its path (``scenario_default.wall_s``)."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _numbers(value, f"{path}.{key}" if path else key)
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            yield from _numbers(value, f"{path}[{i}]")
    elif isinstance(tree, (int, float)) and not isinstance(tree, bool):
        yield path, float(tree)


# ---- the timing helpers ---------------------------------------------------------------------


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


def test_time_runs_returns_the_median_and_the_last_result() -> None:
    calls: list[int] = []

    def run() -> int:
        time.sleep(1e-3)
        calls.append(1)
        return len(calls)

    timing, last = time_runs(run, 3)
    assert last == 3  # no warm-up: exactly the timed runs
    assert len(timing["wall_runs_s"]) == 3
    assert timing["wall_s"] == pytest.approx(float(np.median(timing["wall_runs_s"])))
    assert min(timing["wall_runs_s"]) >= 1e-3
    assert timing["cpu_s"] >= 0.0


def test_timing_rejects_bad_settings() -> None:
    with pytest.raises(InvalidParameterError, match="repeats must be an integer >= 1, got 0"):
        time_call(lambda: None, repeats=0)
    with pytest.raises(InvalidParameterError, match="min_loop_time must be > 0"):
        time_call(lambda: None, min_loop_time=0.0)
    with pytest.raises(InvalidParameterError, match="count must be an integer >= 1, got 0"):
        time_steps(lambda k: None, 0)


def test_settings_for_cli_options() -> None:
    assert settings_for() == BenchSettings()
    quick = settings_for(quick=True, repeats=4, sweep=True)
    assert quick.repeats == 4
    assert quick.sweep
    assert quick.scenario_time < BenchSettings.scenario_time
    with pytest.raises(InvalidParameterError, match="repeats must be an integer >= 1, got 0"):
        settings_for(repeats=0)
    with pytest.raises(InvalidParameterError, match=r"scenario_time must be > 0 \[s\], got -1"):
        BenchSettings(scenario_time=-1.0)


# ---- one real quick run ---------------------------------------------------------------------


def test_quick_run_has_every_part(results: dict[str, Any]) -> None:
    assert set(results) == {
        "machine",
        "settings",
        "pinocchio",
        "dynamics",
        "hybrid",
        "periods",
        "controllers",
        "estimation",
        "scenario_reference",
        "scenario_default",
        "scenario_dp5",
        "compiled_loop",
        "env_steps",
        "batch",
        "pneumatic",
        "tendon",
        "spatial",
        "contact",
        "nmpc",
        "numpy_backend",
        "baseline",
        "fit_jacobian",
        "targets",
        "total_wall_s",
    }  # no "sweep": opt-in
    ran = [key for key in results if key not in {"machine", "settings", "targets", "total_wall_s"}]
    assert ran == [part.key for part in PARTS if part.when(QUICK)]  # the table's order
    assert results["settings"] == {**QUICK.as_dict()}
    assert set(results["dynamics"]) == {"2", "4", "8"}
    steps = results["nmpc"]["steps"]
    assert set(steps) == {"2", "4", "8", STIFF_CASE}
    assert [steps[k]["segments"] for k in ("2", "4", "8", STIFF_CASE)] == [2, 4, 8, 8]
    assert steps[STIFF_CASE]["velocity_weight"] == STIFF_VELOCITY_WEIGHT
    assert steps["8"]["velocity_weight"] == VELOCITY_WEIGHT
    for calls in results["dynamics"].values():
        assert set(calls) == {"forward", "mass_matrix", "bias", "forward_derivatives"}
    assert results["controllers"]["mpc"]["count"] == QUICK.controller_steps
    assert results["controllers"]["mpc_numpy"]["count"] == QUICK.controller_steps
    for controller in ("mpc", "pid"):
        runs = results["compiled_loop"][controller]
        assert runs["speedup"] == pytest.approx(
            runs["compiled"]["real_time_factor"] / runs["python"]["real_time_factor"]
        )
        for run in (runs["compiled"], runs["python"]):
            assert 0.0 < run["controller_share"] < 1.0
    estimation = results["estimation"]
    assert estimation["ekf_update"]["count"] == estimation["mass_matrix_and_bias"]["count"]
    assert estimation["ekf_update"]["count"] == min(
        QUICK.controller_steps, round(QUICK.scenario_time / 1e-3) - 2
    )
    np.testing.assert_allclose(
        estimation["update_over_model"],
        estimation["ekf_update"]["median_s"] / estimation["mass_matrix_and_bias"]["median_s"],
        rtol=1e-12,
    )
    fits = results["fit_jacobian"]
    assert fits["record_s"] == 1.0  # the quick bench's record
    np.testing.assert_allclose(
        fits["speedup"], fits["fd"]["wall_s"] / fits["sensitivity"]["wall_s"], rtol=1e-12
    )
    assert fits["sensitivity"]["jacobians"] >= 1
    assert fits["fd"]["jacobians"] >= 1
    assert results["machine"]["nproc"] >= 1
    assert results["machine"]["compiled_core"] is True
    assert results["machine"]["blas_threads"]["OPENBLAS_NUM_THREADS"] == "1"


def test_quick_run_figures_are_finite_and_positive(results: dict[str, Any]) -> None:
    numbers = dict(_numbers(results))
    assert all(math.isfinite(v) for v in numbers.values())
    times = {k: v for k, v in numbers.items() if k.endswith("_s") or "wall_runs_s[" in k}
    assert len(times) > 50
    # Every time is > 0 except a state time; a CPU time can round to 0 only for a tiny run.
    assert all(v > 0.0 for k, v in times.items() if not k.endswith(("t_s", "cpu_s"))), times
    for key in ("scenario_default", "scenario_dp5"):
        assert results[key]["real_time_factor"] > 0.0
        np.testing.assert_allclose(
            results[key]["real_time_factor"],
            QUICK.scenario_time / results[key]["wall_s"],
            rtol=1e-12,
        )


def test_quick_run_scenarios_are_the_ones_named(results: dict[str, Any]) -> None:
    default, dp5 = results["scenario_default"], results["scenario_dp5"]
    reference = results["scenario_reference"]
    assert default["integrator"] == DEFAULT_INTEGRATOR == "exprb43"
    assert default["physics_dt_s"] == pytest.approx(1e-3)  # its coarsest substep: the period
    assert dp5["integrator"] == reference["integrator"] == "dp5"
    dp5_step = default_physics_step(CurvatureDynamics(PAPER_ARM), 1e-3)
    np.testing.assert_allclose(dp5["physics_dt_s"], dp5_step, rtol=1e-12)
    np.testing.assert_allclose(reference["physics_dt_s"], dp5_step / REFINEMENT, rtol=1e-12)
    np.testing.assert_allclose(reference["physics_dt_s"], 1e-3 / 32, rtol=1e-12)  # 1/32 ms
    assert default["backend"] == dp5["backend"] == "compiled"
    # Accuracy is not timing: both runs are within the 1 µm criterion over the whole run.
    assert 0.0 <= default["tip_distance_to_reference_m"] < 1e-6
    assert 0.0 <= dp5["tip_distance_to_reference_m"] < 1e-6


def test_quick_run_periods_and_numpy_backend(results: dict[str, Any]) -> None:
    periods = results["periods"]
    n = 2
    assert periods["dp5"]["substeps"] * results["scenario_dp5"]["physics_dt_s"] == pytest.approx(
        1e-3
    )
    assert periods["dp5"]["evaluations"] == 6 * periods["dp5"]["substeps"]
    assert periods["exprb43"]["substeps"] >= 1
    assert periods["exprb43"]["evaluations"] == (3 + 2 * n) * periods["exprb43"]["substeps"]
    for name in ("dp5", "exprb43"):
        p = periods[name]
        assert p["per_evaluation_s"] * p["evaluations"] == pytest.approx(p["median_s"])
    assert len(periods["state"]["q"]) == len(periods["state"]["tau"]) == n
    numpy = results["numpy_backend"]
    assert numpy["scenario"]["backend"] == "numpy"
    assert numpy["scenario"]["integrator"] == results["scenario_default"]["integrator"]
    assert len(numpy["scenario"]["wall_runs_s"]) == 1
    np.testing.assert_allclose(
        numpy["forward_numpy_over_compiled"],
        numpy["forward"]["median_s"] / results["dynamics"]["2"]["forward"]["median_s"],
        rtol=1e-12,
    )
    np.testing.assert_allclose(
        numpy["scenario_numpy_over_compiled"],
        numpy["scenario"]["wall_s"] / results["scenario_default"]["wall_s"],
        rtol=1e-12,
    )


def test_quick_run_contact(results: dict[str, Any]) -> None:
    """The press scenario among its table and in free space, timed alike, their difference
    per period; one evaluation of the contacts at a touching state on each path."""
    contact = results["contact"]
    press, free = contact["press"], contact["free_space"]
    for run in (press, free):
        assert run["t_final_s"] == QUICK.scenario_time
        np.testing.assert_allclose(run["real_time_factor"], run["t_final_s"] / run["wall_s"])
    periods = round(QUICK.scenario_time / 1e-3)
    np.testing.assert_allclose(
        contact["contact_cost_per_period_s"], (press["wall_s"] - free["wall_s"]) / periods
    )
    assert 0.0 <= press["final_force_n"] <= press["peak_force_n"]
    evaluation = contact["evaluation"]
    assert evaluation["touching"]
    for key in ("numpy_s", "forward_s", *(["compiled_s"] if "compiled_s" in evaluation else [])):
        assert evaluation[key]["median_s"] > 0.0


@pytest.mark.parametrize("part", ["pneumatic", "tendon"])
def test_quick_run_pneumatic_ramp(results: dict[str, Any], part: str) -> None:
    """The pneumatic and the tendon ramps on both paths: the default integrator, the same
    run to round-off (tests/model/test_actuated_core.py, test_tendons.py), accurate to the
    1 µm criterion, against 4x finer DP5."""
    pneumatic = results[part]
    compiled, numpy = pneumatic["compiled"], pneumatic["numpy"]
    assert (compiled["backend"], numpy["backend"]) == ("compiled", "numpy")
    assert compiled["integrator"] == numpy["integrator"] == DEFAULT_INTEGRATOR
    assert len(numpy["wall_runs_s"]) == 1
    assert len(compiled["wall_runs_s"]) == QUICK.scenario_repeats
    np.testing.assert_allclose(
        pneumatic["numpy_over_compiled"], numpy["wall_s"] / compiled["wall_s"], rtol=1e-12
    )
    assert 0.0 <= pneumatic["tip_distance_numpy_m"] < 1e-9
    assert 0.0 <= compiled["tip_distance_to_reference_m"] < 1e-6
    assert pneumatic["reference"]["integrator"] == "dp5"
    np.testing.assert_allclose(pneumatic["reference"]["physics_dt_s"], 1e-3 / 32, rtol=1e-12)
    assert 0.0 < compiled["controller_time_total_s"] < compiled["wall_s"]


def test_quick_run_spatial(results: dict[str, Any]) -> None:
    """The spatial forward against the bare calls of its 16-joint chain, and the MPC along
    the 3-D ramp on both arms: default integrator, compiled core, accurate to the 1 µm
    criterion against 4x finer DP5 over the whole run (no timing is asserted)."""
    spatial = results["spatial"]
    forward = spatial["forward"]
    assert (forward["n"], forward["joints"], forward["backend"]) == (6, 16, "compiled")
    np.testing.assert_allclose(
        forward["forward_over_bare"],
        forward["forward"]["median_s"] / forward["bare"]["median_s"],
        rtol=1e-12,
    )
    for key, arm in (("mpc", SPATIAL_PAPER_ARM), ("mpc_elongating", ELONGATING_ARM)):
        run = spatial[key]
        assert run["n"] == arm.n_coordinates
        assert run["integrator"] == DEFAULT_INTEGRATOR
        assert run["backend"] == "compiled"
        assert len(run["wall_runs_s"]) == QUICK.scenario_repeats
        np.testing.assert_allclose(
            run["real_time_factor"], QUICK.scenario_time / run["wall_s"], rtol=1e-12
        )
        reference = run["reference"]
        assert reference["integrator"] == "dp5"
        step = default_physics_step(CurvatureDynamics(arm), 1e-3) / REFINEMENT
        np.testing.assert_allclose(reference["physics_dt_s"], step, rtol=1e-12)
        assert 0.0 <= run["tip_distance_to_reference_m"] < 1e-6
        assert 0.0 < run["controller_share"] < 1.0


def test_spatial_ramp_turns_the_paper_ramp_into_bending_vectors() -> None:
    times = np.array([0.0, 0.7, 1.2, 2.0])
    angles = np.array([paper_ramp(t) for t in times])
    c, s = np.cos(np.pi / 3), np.sin(np.pi / 3)
    bending = SpatialRamp(SPATIAL_PAPER_ARM).samples(times)
    expected = np.column_stack((angles[:, 0], 0 * angles[:, 0], c * angles[:, 1], s * angles[:, 1]))
    np.testing.assert_allclose(bending, expected, rtol=1e-15, atol=0)
    elongating = SpatialRamp(ELONGATING_ARM)
    rows = elongating.samples(times)
    np.testing.assert_allclose(rows[:, [0, 1, 3, 4]], expected, rtol=1e-15, atol=0)
    np.testing.assert_allclose(rows[:, [2, 5]], 0.0, atol=0)  # elongations held at 0
    for t, row in zip(times, rows, strict=True):
        np.testing.assert_allclose(elongating(t), row, rtol=1e-15, atol=0)


def test_the_bench_spatial_arms_are_the_trunk_file_and_the_paper_arm() -> None:
    models = Path(__file__).resolve().parents[2] / "models"
    trunk = load_arm(models / "spatial_trunk.toml")
    assert ELONGATING_ARM.segments == trunk.segments[:2]
    assert ELONGATING_ARM.gravity == trunk.gravity
    assert ELONGATING_ARM.actuator is None
    for spatial, planar in zip(SPATIAL_PAPER_ARM.segments, PAPER_ARM.segments, strict=True):
        assert spatial.spatial
        assert not spatial.elongation
        for field in ("length", "mass", "stiffness", "damping", "inertia"):
            assert getattr(spatial, field) == getattr(planar, field)
    assert SPATIAL_PAPER_ARM.gravity == (0.0, 0.0, -9.81)


def test_the_bench_pneumatic_arm_is_the_model_file() -> None:
    from softmpc.bench.scenarios import PNEUMATIC_ARM

    models = Path(__file__).resolve().parents[2] / "models"
    assert load_arm(models / "pneumatic_finger.toml") == PNEUMATIC_ARM


def test_the_bench_tendon_arm_is_the_model_file() -> None:
    from softmpc.bench.scenarios import TENDON_ARM

    models = Path(__file__).resolve().parents[2] / "models"
    assert load_arm(models / "tendon_finger.toml") == TENDON_ARM


def test_quick_run_checks_every_target(results: dict[str, Any]) -> None:
    checked = results["targets"]
    assert [t["name"] for t in checked] == [t.name for t in TARGETS]
    for target, row in zip(TARGETS, checked, strict=True):
        assert row == target.check(results)  # recomputed from the figures in the JSON
        at_most = row["relation"] == "<="
        assert at_most == target.at_most
        if row["value"] is None:  # skipped: an optional dependency or a full-bench-only part
            assert row["met"] is None
            continue
        within = row["value"] <= row["limit"] if at_most else row["value"] >= row["limit"]
        assert row["met"] == within
    names = {t["name"]: t for t in checked}
    np.testing.assert_allclose(
        names["forward / bare Pinocchio calls"]["value"],
        results["dynamics"]["2"]["forward"]["median_s"] / results["pinocchio"]["median_s"],
        rtol=1e-12,
    )
    np.testing.assert_allclose(
        names["3 s MPC ramp, default simulate(), real-time factor"]["value"],
        results["scenario_default"]["real_time_factor"],
        rtol=1e-12,
    )
    assert names["3 s MPC ramp, default simulate(), real-time factor"]["limit"] == 15.0
    dynamics = results["dynamics"]["2"]
    np.testing.assert_allclose(
        names["forward_derivatives / forward, 2 segments"]["value"],
        dynamics["forward_derivatives"]["median_s"] / dynamics["forward"]["median_s"],
        rtol=1e-12,
    )
    assert names["forward_derivatives / forward, 2 segments"]["limit"] == 10.0


def test_quick_run_table_and_output(quick_run: dict[str, Any]) -> None:
    table, err = quick_run["stdout"], quick_run["stderr"]
    for label in (
        "Pinocchio crba + rnea",
        "forward, 8 segments",
        "Panda + finger, HybridRobot.forward",
        "forward_derivatives, 2 segments",
        "DP5 control period in the compiled core",
        "exprb43 control period in the compiled core",
        "AnalyticMPC step",
        "default simulate(), wall time",
        "integrator='dp5', wall time",
        "reference run",
        "pneumatic ramp, default simulate(), compiled backend, wall time",
        "pneumatic ramp, default simulate(), numpy backend, wall time",
        "tip distance to 4x finer DP5, pneumatic ramp",
        "spatial arm (2 elongating segments), Pinocchio crba + rnea",
        "spatial arm (2 elongating segments), forward",
        "spatial MPC ramp, the paper's arm of spatial segments, default simulate(), wall time",
        "spatial MPC ramp, 2 elongating segments, default simulate(), wall time",
        "backend='numpy'",
        "SymPy",
        "| target | measured | limit | |",
    ):
        assert label in table
    for target in quick_run["results"]["targets"]:
        verdict = {None: "skipped", True: "met", False: "MISSED"}[target["met"]]
        assert f"| {target['name']} | " in table
        assert any(
            line.startswith(f"| {target['name']} |") and line.endswith(f"| {verdict} |")
            for line in table.splitlines()
        )
    verdicts = ("| met |", "| MISSED |", "| skipped |")
    targets_part = table.split("| target | measured |")[1]
    # One verdict per target, in the last column (a skipped one says so in both columns).
    assert sum(line.endswith(verdicts) for line in targets_part.splitlines()) == len(TARGETS)
    # A short run: the table says only the full bench measures the paper's scenario.
    assert f"the ramp over {QUICK.scenario_time:g} s, not the paper's 3 s" in table
    assert f"wrote {quick_run['path']}" in table
    assert "measuring scenario (default integrator) ..." in err
    assert not list(quick_run["path"].parent.glob(".*partial*"))  # the staging file renamed


# ---- the targets and the report on given figures --------------------------------------------


def test_target_met_missed_and_not_finite(results: dict[str, Any]) -> None:
    fake = json.loads(json.dumps(results))
    fake["pinocchio"]["median_s"] = 1e-6
    fake["dynamics"]["2"]["forward"]["median_s"] = 2.5e-6
    first = TARGETS[0].check(fake)
    assert first["met"]
    assert first["value"] == pytest.approx(2.5)
    fake["dynamics"]["2"]["forward"]["median_s"] = 3.5e-6
    assert not TARGETS[0].check(fake)["met"]
    at_least = Target("speed", "x", 15.0, False, lambda r: r["v"])
    assert at_least.check({"v": 15.0})["met"]
    assert not at_least.check({"v": 14.9})["met"]
    assert not at_least.check({"v": math.inf})["met"]  # never met by a non-finite value
    assert not at_least.check({"v": math.nan})["met"]


def test_table_of_a_full_run_has_no_short_note(results: dict[str, Any]) -> None:
    full = json.loads(json.dumps(results))
    full["settings"]["scenario_time"] = BenchSettings.scenario_time
    full["machine"]["load_average_1min"] = None
    table = format_table(full)
    assert "short settings" not in table
    assert "load average unknown" in table


def test_write_json_refuses_nan(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not JSON compliant"):
        write_json({"x": math.nan}, tmp_path / "bad.json")
    assert not (tmp_path / "bad.json").exists()


# ---- the SymPy baseline and the CLI's errors ------------------------------------------------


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


def test_cli_bench_rejects_bad_repeats(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--repeats", "0"]) == 2
    assert "repeats must be an integer >= 1, got 0" in capsys.readouterr().err


def test_quick_run_env_steps_replay_the_same_physics(results: dict[str, Any]) -> None:
    """The env's row steps the MPC ramp's commands through softmpc/SoftArm-v0 and through
    simulate(): the same plant along the same path (no timing is asserted)."""
    pytest.importorskip("gymnasium", reason="pip install 'softmpc[gym]'")
    e = results["env_steps"]
    assert e["steps"] == round(QUICK.scenario_time / 1e-3)
    assert e["final_q_difference_rad"] < 1e-9
    for part in ("env", "simulate"):
        np.testing.assert_allclose(
            e[part]["steps_per_s"], e["steps"] / e[part]["wall_s"], rtol=1e-12
        )
    np.testing.assert_allclose(
        e["env_over_simulate"], e["env"]["steps_per_s"] / e["simulate"]["steps_per_s"], rtol=1e-12
    )
    assert "Gymnasium env steps" in format_table(results)


def test_quick_run_vector_env_against_sync_vector_env(quick_run: dict[str, Any]) -> None:
    b = quick_run["results"]["batch"]
    assert b["num_envs"] == 64
    assert b["max_difference"] <= 1e-10  # the same plants, step and actions: the same figures
    # the vector env's fixed-step exprb43 against the single env's error-controlled one:
    # docs/batch.md's accuracy, not the same figures
    assert 0.0 < b["default_q_difference_rad"] < 1e-3
    for way in ("sync_default", "sync_dp5", "vector_dp5", "vector"):
        np.testing.assert_allclose(
            b[way]["env_steps_per_s"], 64 * b["steps"] / b[way]["wall_s"], rtol=1e-12
        )
    for ratio, (top, bottom) in {
        "vector_over_sync_default": ("vector", "sync_default"),
        "vector_dp5_over_sync_dp5": ("vector_dp5", "sync_dp5"),
        "vector_over_sync_dp5": ("vector", "sync_dp5"),
    }.items():
        np.testing.assert_allclose(
            b[ratio], b[top]["env_steps_per_s"] / b[bottom]["env_steps_per_s"], rtol=1e-12
        )
    assert (
        "| vector env (make_vec, vector_entry_point), N = 64, random actions |"
        in (quick_run["stdout"])
    )
