"""Sweeps and Monte Carlo studies on Dask (softmpc.studies.sweep, ``softmpc sweep``).

Every closed-loop run here is tiny (t_final 0.05 s at physics_dt 2e-4 s, a fraction of a
second each) so the file runs in seconds; the local clusters have 2 worker processes and
every test checks that no process it started is left behind.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import psutil
import pyarrow.parquet as pq
import pytest
from distributed import Client, LocalCluster

from softmpc.cli import main
from softmpc.errors import ConfigError, OutputExistsError
from softmpc.studies import sweep

TINY = """
[study]
name = "tiny"
scenario = "ramp"
controllers = ["mpc", "pid"]
t_final = 0.05
physics_dt = 2e-4
seed = 3

[grid]
"plant.mass_scale" = [0.8, 1.2]
"plant.stiffness_scale" = {start = 0.9, stop = 1.1, num = 2}
"""


def _is_resource_tracker(proc: psutil.Process) -> bool:
    # multiprocessing starts one resource tracker per interpreter, on first use, and keeps
    # it (idle, shared by every later cluster) until the interpreter exits: it is not part
    # of any cluster.
    try:
        return "multiprocessing.resource_tracker" in " ".join(proc.cmdline())
    except psutil.NoSuchProcess:
        return False


def _running_children() -> set[int]:
    alive = set()
    for proc in psutil.Process().children(recursive=True):
        try:
            if proc.status() != psutil.STATUS_ZOMBIE and not _is_resource_tracker(proc):
                alive.add(proc.pid)
        except psutil.NoSuchProcess:
            pass
    return alive


@pytest.fixture(autouse=True)
def no_leftover_processes():
    """Every process a test starts (cluster workers, nannies) has ended after the test."""
    before = _running_children()
    yield
    deadline = time.monotonic() + 10.0
    while (extra := _running_children() - before) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert extra == set(), f"processes left running: {sorted(extra)}"


def _journal_rows(out: Path) -> list[dict]:
    lines = (out / sweep.JOURNAL_NAME).read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines[1:]]


def _write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _study(text: str = TINY) -> sweep.Study:
    return sweep.study_from_mapping(sweep.tomllib.loads(text))


# ---- points, determinism ----------------------------------------------------------------


def test_grid_points_are_the_cartesian_product_with_controllers_innermost():
    study = _study()
    points = study.points()
    assert study.n_points == 2 * 2 * 2
    assert [p.index for p in points] == list(range(8))
    assert [p.controller for p in points] == ["mpc", "pid"] * 4
    cells = [dict(p.values) for p in points[::2]]
    assert cells == [
        {"plant.mass_scale": m, "plant.stiffness_scale": k} for m in (0.8, 1.2) for k in (0.9, 1.1)
    ]
    assert all(p.sample is None for p in points)


MC = """
[study]
name = "mc"
controllers = ["pid"]
t_final = 0.05
physics_dt = 2e-4
seed = 11

[monte_carlo]
samples = 3

[monte_carlo.parameters]
"plant.mass_scale" = {distribution = "uniform", low = 0.7, high = 1.3}
"plant.damping_scale" = {distribution = "truncnormal", mean = 1.0, std = 0.2, low = 0.5, high = 1.5}
"""


def test_monte_carlo_draws_depend_only_on_seed_sample_and_name():
    study = _study(MC)
    first = [p.values for p in study.points()]
    assert first == [p.values for p in _study(MC).points()]
    # Another seed gives other plants; the same seed in a different file order gives the same.
    other_seed = _study(MC.replace("seed = 11", "seed = 12"))
    assert [p.values for p in other_seed.points()] != first
    swapped = (
        MC.replace('"plant.mass_scale" = {distribution = "uniform", low = 0.7, high = 1.3}\n', "")
        + '"plant.mass_scale" = {distribution = "uniform", low = 0.7, high = 1.3}\n'
    )
    by_name = [dict(p.values) for p in _study(swapped).points()]
    assert by_name == [dict(v) for v in first]
    # Dropping one parameter leaves the other's draws unchanged.
    mass_only = MC.split('"plant.damping_scale"')[0]
    assert [dict(p.values)["plant.mass_scale"] for p in _study(mass_only).points()] == [
        dict(v)["plant.mass_scale"] for v in first
    ]


def test_monte_carlo_distributions_have_the_stated_moments():
    n = 4000
    cases = {
        "uniform": ({"low": 0.7, "high": 1.3}, 1.0, 0.6 / np.sqrt(12.0)),
        "normal": ({"mean": 2.0, "std": 0.5}, 2.0, 0.5),
        "lognormal": ({"mean": 0.0, "sigma": 0.1}, np.exp(0.005), None),
    }
    for kind, (params, mean, std) in cases.items():
        study = sweep.Study(
            controllers=("pid",),
            samples=n,
            distributions=(("pid.kp", sweep.Distribution(kind, params)),),
        )
        draws = np.array([study.draws(k)["pid.kp"] for k in range(n)])
        np.testing.assert_allclose(draws.mean(), mean, atol=4 * draws.std() / np.sqrt(n))
        if std is not None:
            np.testing.assert_allclose(draws.std(), std, rtol=0.05)
        if kind == "uniform":
            assert draws.min() >= 0.7
            assert draws.max() <= 1.3
    trunc = sweep.Distribution("truncnormal", {"mean": 1.0, "std": 1.0, "low": 0.9, "high": 1.1})
    rng = np.random.default_rng(0)
    values = np.array([trunc.draw(rng) for _ in range(500)])
    assert values.min() >= 0.9
    assert values.max() <= 1.1


def test_monte_carlo_study_gives_the_same_table_twice(tmp_path):
    study = _study(MC)
    a = sweep.run_study(study, tmp_path / "a", workers=0)
    b = sweep.run_study(study, tmp_path / "b", workers=0)
    assert a.rows == b.rows
    assert [r["sample"] for r in a.rows] == [0, 1, 2]
    for row, point in zip(a.rows, study.points(), strict=True):
        assert {k: row[k] for k, _ in point.values} == dict(point.values)
        assert row["status"] == "ok"
    assert (tmp_path / "a" / "table.csv").read_bytes() == (
        tmp_path / "b" / "table.csv"
    ).read_bytes()
    assert (tmp_path / "a" / "distributions.png").stat().st_size > 0


# ---- cluster vs serial, resume, failures ------------------------------------------------


def test_cli_sweep_on_a_two_worker_cluster_equals_the_serial_run(tmp_path, capsys):
    path = _write(tmp_path, TINY)
    assert main(["sweep", str(path), "--out", str(tmp_path / "cluster"), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "ran 8 points" in out
    assert "## mpc: 4 ok, 0 failed" in out
    serial = sweep.run_study(sweep.load_study(path), tmp_path / "serial", workers=0)
    cluster_rows = _journal_rows(tmp_path / "cluster")
    assert sorted(cluster_rows, key=lambda r: r["index"]) == serial.rows
    for name in ("table.csv", "summary.json", "summary.md"):
        assert (tmp_path / "cluster" / name).read_bytes() == (
            tmp_path / "serial" / name
        ).read_bytes()
    table = pq.read_table(tmp_path / "cluster" / "table.parquet").to_pylist()
    assert table == [{k: r.get(k) for k in table[0]} for r in serial.rows]
    assert (tmp_path / "cluster" / "heatmap.png").stat().st_size > 0


def test_interrupted_cluster_sweep_resumes_to_the_uninterrupted_table(tmp_path, capsys):
    path = _write(tmp_path, TINY)
    study = sweep.load_study(path)
    full = sweep.run_study(study, tmp_path / "full", workers=0)

    seen = []

    def interrupt_after_three(row):
        seen.append(row["index"])
        if len(seen) == 3:
            raise KeyboardInterrupt

    out = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        sweep.run_study(study, out, workers=2, on_row=interrupt_after_three)
    journal = out / sweep.JOURNAL_NAME
    assert len(journal.read_text().splitlines()) == 1 + 3
    with journal.open("a") as fh:  # killed while writing a line
        fh.write('{"index": 7, "controller": "pi')
    with pytest.raises(OutputExistsError, match="--resume"):
        sweep.run_study(study, out, workers=0)

    # Resume on an existing scheduler (which the command must leave running).
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        args = ["sweep", str(path), "--out", str(out), "--resume"]
        assert main([*args, "--scheduler", cluster.scheduler_address]) == 0
        assert len(client.scheduler_info()["workers"]) == 2
    printed = capsys.readouterr().out
    assert "tiny: 5 of 8 points to run" in printed
    assert "ran 5 points" in printed
    resumed = _journal_rows(out)
    assert len(resumed) == 8
    assert sorted(resumed, key=lambda r: r["index"]) == full.rows
    assert (out / "table.csv").read_bytes() == (tmp_path / "full" / "table.csv").read_bytes()
    # Nothing is left to do, and a journal of another study is refused.
    again = sweep.run_study(study, out, workers=0, resume=True)
    assert again.n_run == 0
    assert again.rows == full.rows
    with pytest.raises(ConfigError, match="different study"):
        sweep.run_study(_study(TINY.replace("seed = 3", "seed = 4")), out, resume=True)


def test_a_failing_point_is_recorded_and_the_rest_completes(tmp_path, capsys):
    text = TINY.replace(
        '"plant.stiffness_scale" = {start = 0.9, stop = 1.1, num = 2}',
        '"sim.physics_dt" = [2e-4, 1e-3]',  # 1 ms: the paper's unstable step (PAPER-NOTES 8)
    ).replace("physics_dt = 2e-4\n", "")
    path = _write(tmp_path, text)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--serial"]) == 0
    assert "8 rows, 4 failed" in capsys.readouterr().out
    rows = _journal_rows(tmp_path / "out")
    for row in rows:
        if row["sim.physics_dt"] == 1e-3:
            assert row["status"] == "failed"
            assert row["error"].startswith("SimulationDiverged: simulation diverged")
        else:
            assert row["status"] == "ok"
            assert row["error"] == ""
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["controllers"]["pid"]["n_failed"] == 2
    assert summary["controllers"]["pid"]["n_ok"] == 2
    assert (tmp_path / "out" / "heatmap.png").stat().st_size > 0


# ---- summary ----------------------------------------------------------------------------


def test_summary_worst_case_and_quantiles_per_controller(rng):
    study = sweep.Study(grid=(("plant.mass_scale", (0.8, 0.9, 1.0, 1.1, 1.2, 1.3)),))
    rows = []
    for p in study.points():
        row = {"index": p.index, "controller": p.controller, **dict(p.values)}
        row.update(status="ok", error="", warning="", err=float(rng.uniform()))
        rows.append(row)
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


# ---- bad study files --------------------------------------------------------------------

BAD_STUDIES = {
    "unknown parameter": (
        TINY.replace('"plant.mass_scale"', '"plant.mas_scale"'),
        r"unknown parameter 'plant.mas_scale'; did you mean 'plant.mass_scale'",
    ),
    "empty axis": (
        TINY.replace('"plant.mass_scale" = [0.8, 1.2]', '"plant.mass_scale" = []'),
        r"grid.plant.mass_scale is empty",
    ),
    "unknown distribution": (
        MC.replace('distribution = "uniform"', 'distribution = "unifrom"'),
        r"monte_carlo.parameters.plant.mass_scale.distribution: unknown distribution "
        r"'unifrom'; did you mean 'uniform'",
    ),
    "low >= high": (
        MC.replace("low = 0.7, high = 1.3", "low = 1.3, high = 0.7"),
        r"monte_carlo.parameters.plant.mass_scale: uniform needs low < high, got low=1.3",
    ),
    "negative std": (
        MC.replace("std = 0.2", "std = -0.2"),
        r"monte_carlo.parameters.plant.damping_scale: truncnormal spread must be >= 0",
    ),
    "missing distribution parameter": (
        MC.replace(", high = 1.3}", "}"),
        r"uniform takes parameters low, high, got low",
    ),
    "unknown key": (
        TINY.replace("t_final = 0.05", "t_finel = 0.05"),
        r"unknown key 'study.t_finel'; did you mean 't_final'",
    ),
    "bad grid value": (
        TINY.replace("[0.8, 1.2]", "[0.8, -1.2]"),
        r"grid.plant.mass_scale must be > 0, got -1.2",
    ),
    "parameter of an absent controller": (
        TINY.replace('controllers = ["mpc", "pid"]', 'controllers = ["pid"]').replace(
            '"plant.mass_scale"', '"mpc.psi_tau"'
        ),
        r"parameter mpc.psi_tau applies to 'mpc' controllers, but the study runs \['pid'\]",
    ),
    "unknown controller": (
        TINY.replace('["mpc", "pid"]', '["mpc", "pd"]'),
        r"unknown controller 'pd'; did you mean 'pid'",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_STUDIES))
def test_bad_study_file_is_one_line_naming_the_field_and_exit_2(tmp_path, capsys, case):
    text, message = BAD_STUDIES[case]
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--serial"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert err.startswith(f"softmpc: error: {path}: ")
    with pytest.raises(ConfigError, match=message):
        sweep.load_study(path)
    assert not out.exists()


def test_existing_journal_without_resume_is_exit_2(tmp_path, capsys):
    path = _write(tmp_path, MC)
    out = tmp_path / "out"
    (out).mkdir()
    (out / sweep.JOURNAL_NAME).write_text('{"study": "x"}\n')
    assert main(["sweep", str(path), "--out", str(out), "--serial"]) == 2
    assert "pass --resume to continue that sweep or --force" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out), "--serial", "--resume"]) == 2
    assert "was written by a different study" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out), "--serial", "--force"]) == 0


def test_shipped_studies_load():
    root = Path(__file__).resolve().parents[1] / "scripts" / "studies"
    grid = sweep.load_study(root / "robustness_grid.toml")
    assert [n for n, _ in grid.grid] == ["plant.mass_scale", "plant.stiffness_scale"]
    for _, values in grid.grid:  # {start, stop, num} gives clean decimals, not 0.79999...
        assert values == (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
    assert set(grid.controllers) == {"mpc", "pid"}
    mc = sweep.load_study(root / "monte_carlo.toml")
    assert mc.samples == 200
    assert mc.n_points == 200 * len(mc.controllers)


def test_study_arm_from_a_file_relative_to_the_study_or_inline(tmp_path):
    from softmpc.io.arm_file import load_arm

    arm_text = """
[[segments]]
length = 0.067
mass = 0.030
stiffness = 0.068
damping = 0.0029

[[segments]]
length = 0.077
mass = 0.035
stiffness = 0.070
damping = 0.0029
"""
    (tmp_path / "arms").mkdir()
    _write(tmp_path / "arms", arm_text, "heavy.toml")
    path = _write(tmp_path, TINY.replace('name = "tiny"', 'name = "tiny"\narm = "arms/heavy.toml"'))
    study = sweep.load_study(path)
    assert study.arm == load_arm(tmp_path / "arms" / "heavy.toml")
    np.testing.assert_allclose(study.arm.masses, [0.030, 0.035], rtol=0, atol=0)
    assert study.fingerprint() != _study().fingerprint()
    inline = _study(
        TINY.replace(
            'name = "tiny"',
            'name = "tiny"\narm = {segments = [{length = 0.1, mass = 0.02, stiffness = 0.07, '
            "damping = 0.003}, {length = 0.1, mass = 0.02, stiffness = 0.07, damping = 0.003}]}",
        )
    )
    np.testing.assert_allclose(inline.arm.lengths, [0.1, 0.1], rtol=0, atol=0)
    with pytest.raises(ConfigError, match=r"study.arm: unknown key 'segments\[0\].mas'"):
        _study(TINY.replace('name = "tiny"', 'name = "tiny"\narm = {segments = [{mas = 1}]}'))


def test_every_registered_controller_runs_and_family_parameters_reach_it(tmp_path):
    from softmpc.model.dynamics import CurvatureDynamics

    names = sorted(sweep.CONTROLLERS)
    assert {"mpc", "pid", "constrained_mpc", "integral_mpc", "computed_torque"} <= set(names)
    study = sweep.Study(controllers=tuple(names), t_final=0.02, physics_dt=2e-4)
    outcome = sweep.run_study(study, tmp_path / "out", workers=0)
    assert [r["controller"] for r in outcome.rows] == names
    assert [r["status"] for r in outcome.rows] == ["ok"] * len(names), outcome.rows
    # mpc.* parameters set every controller of the mpc family: Ψ_τ doubles, Ψ_q becomes
    # uniform over the prediction steps.
    dyn = CurvatureDynamics(study.arm)
    values = {"mpc.psi_tau_scale": 2.0, "mpc.psi_q": 300.0}
    for name in ("mpc", "constrained_mpc"):
        base = sweep._controller_for(study, name, {}, dyn)
        scaled = sweep._controller_for(study, name, values, dyn)
        np.testing.assert_allclose(scaled.psi_tau, 2.0 * base.psi_tau, rtol=1e-15, atol=0)
        np.testing.assert_allclose(scaled.psi_q, 300.0 * np.eye(4), rtol=1e-15, atol=0)
    inner = sweep._controller_for(study, "integral_mpc", values, dyn).mpc
    np.testing.assert_allclose(inner.psi_q, 300.0 * np.eye(4), rtol=1e-15, atol=0)


def test_benchmark_throughput_reports_consistent_numbers():
    r = sweep.benchmark_throughput(n_points=2, t_final=0.005, workers=2, repeats=1)
    assert (r["n_points"], r["workers"], r["repeats"]) == (2, 2, 1)
    assert len(r["serial_runs_s"]) == len(r["cluster_runs_s"]) == 1
    np.testing.assert_allclose(r["serial_per_s"], 2 / r["serial_runs_s"][0], rtol=1e-12)
    np.testing.assert_allclose(r["cluster_per_s"], 2 / r["cluster_runs_s"][0], rtol=1e-12)
    np.testing.assert_allclose(r["speedup"], r["cluster_per_s"] / r["serial_per_s"], rtol=1e-12)
    assert 0.0 < r["cluster_efficiency"][0] <= 1.0
    assert r["serial_cpu_per_simulation_s"] > 0.0
    assert r["cluster_cpu_per_simulation_s"] > 0.0
    assert r["cluster_startup_s"] > 0.0
