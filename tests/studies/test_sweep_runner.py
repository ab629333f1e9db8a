"""Running sweeps (softmpc.studies.sweep.runner, .journal, .point, .throughput and
``softmpc sweep``): serially, on 2-worker local clusters and on an existing scheduler.
Every test checks that no process it started is left behind."""

from __future__ import annotations

import json
import re
import socket
import sys
import time

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from distributed import Client, LocalCluster
from sweep_studies import MC, TINY, journal_rows, study, write_study

from softmpc.cli import main
from softmpc.controllers import CONTROLLERS
from softmpc.errors import (
    ConfigError,
    InvalidParameterError,
    MissingDependencyError,
    OutputExistsError,
    SoftMPCError,
)
from softmpc.studies import sweep

pytestmark = pytest.mark.usefixtures("no_leftover_processes")


def test_monte_carlo_study_gives_the_same_table_twice(tmp_path):
    s = study(MC)
    a = sweep.run_study(s, tmp_path / "a", workers=0)
    b = sweep.run_study(s, tmp_path / "b", workers=0)
    assert a.rows == b.rows
    assert [r["sample"] for r in a.rows] == [0, 1, 2]
    for row, point in zip(a.rows, s.points(), strict=True):
        assert {k: row[k] for k, _ in point.values} == dict(point.values)
        assert row["status"] == "ok"
    assert (tmp_path / "a" / "table.csv").read_bytes() == (
        tmp_path / "b" / "table.csv"
    ).read_bytes()
    assert (tmp_path / "a" / "distributions.png").stat().st_size > 0


def test_cli_sweep_on_a_two_worker_cluster_equals_the_serial_run(tmp_path, capsys):
    path = write_study(tmp_path, TINY)
    assert main(["sweep", str(path), "--out", str(tmp_path / "cluster"), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "ran 8 points" in out
    assert "## mpc: 4 ok, 0 failed" in out
    serial = sweep.run_study(sweep.load_study(path), tmp_path / "serial", workers=0)
    cluster_rows = journal_rows(tmp_path / "cluster")
    assert sorted(cluster_rows, key=lambda r: r["index"]) == serial.rows
    for name in ("table.csv", "summary.json", "summary.md"):
        assert (tmp_path / "cluster" / name).read_bytes() == (
            tmp_path / "serial" / name
        ).read_bytes()
    table = pq.read_table(tmp_path / "cluster" / "table.parquet").to_pylist()
    assert table == [{k: r.get(k) for k in table[0]} for r in serial.rows]
    assert (tmp_path / "cluster" / "heatmap.png").stat().st_size > 0


def test_interrupted_cluster_sweep_resumes_to_the_uninterrupted_table(tmp_path, capsys):
    path = write_study(tmp_path, TINY)
    s = sweep.load_study(path)
    full = sweep.run_study(s, tmp_path / "full", workers=0)

    seen = []

    def interrupt_after_three(row):
        seen.append(row["index"])
        if len(seen) == 3:
            raise KeyboardInterrupt

    out = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        sweep.run_study(s, out, workers=2, on_row=interrupt_after_three)
    journal = out / sweep.JOURNAL_NAME
    assert len(journal.read_text().splitlines()) == 1 + 3
    with journal.open("a") as fh:  # killed while writing a line
        fh.write('{"index": 7, "controller": "pi')
    with pytest.raises(OutputExistsError, match="--resume"):
        sweep.run_study(s, out, workers=0)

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
    resumed = journal_rows(out)
    assert len(resumed) == 8
    assert sorted(resumed, key=lambda r: r["index"]) == full.rows
    assert (out / "table.csv").read_bytes() == (tmp_path / "full" / "table.csv").read_bytes()
    # Nothing is left to do, and a journal of another study is refused.
    again = sweep.run_study(s, out, workers=0, resume=True)
    assert again.n_run == 0
    assert again.rows == full.rows
    with pytest.raises(ConfigError, match="different study"):
        sweep.run_study(study(TINY.replace("seed = 3", "seed = 4")), out, resume=True)


def test_a_failing_point_is_recorded_and_the_rest_completes(tmp_path, capsys):
    # DP5 at physics_dt = 1 ms is beyond its stable step on the paper's arm (0.29 ms for
    # the lightest plant): those points diverge; the fixed-step integrator is named so.
    text = (
        TINY.replace(
            '"plant.stiffness_scale" = {start = 0.9, stop = 1.1, num = 2}',
            '"sim.physics_dt" = [2e-4, 1e-3]',
        )
        .replace("physics_dt = 2e-4\n", "")
        .replace("seed = 3", 'seed = 3\nintegrator = "dp5"')
    )
    path = write_study(tmp_path, text)
    # The study ran to its end, but points failed: exit code 3, not 0, and one line says so.
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--serial"]) == 3
    captured = capsys.readouterr()
    assert "8 rows, 4 failed" in captured.out
    assert captured.err.splitlines() == [
        f"softmpc sweep: 4 of 8 points failed (their errors are in {tmp_path / 'out'}"
        "/table.csv, column error)"
    ]
    rows = journal_rows(tmp_path / "out")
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


def test_a_sweep_over_the_integrator_runs_each_as_the_study_field_would(tmp_path):
    text = TINY.replace(
        '"plant.stiffness_scale" = {start = 0.9, stop = 1.1, num = 2}',
        '"sim.integrator" = ["dp5", "exprb43"]',
    )
    s = study(text)
    outcome = sweep.run_study(s, tmp_path / "axis", workers=0)
    assert [r["status"] for r in outcome.rows] == ["ok"] * 8
    assert [r["sim.integrator"] for r in outcome.rows[:4]] == ["dp5"] * 2 + ["exprb43"] * 2
    # Each row equals the row of a study that names its integrator in [study].
    for integrator in ("dp5", "exprb43"):
        fixed = study(
            TINY.replace("seed = 3", f'seed = 3\nintegrator = "{integrator}"').replace(
                '"plant.stiffness_scale" = {start = 0.9, stop = 1.1, num = 2}\n', ""
            )
        )
        mine = [r for r in outcome.rows if r["sim.integrator"] == integrator]
        theirs = sweep.run_study(fixed, tmp_path / integrator, workers=0).rows
        assert len(mine) == len(theirs) == 4
        for a, b in zip(mine, theirs, strict=True):
            assert a["curvature_error_rms_rad"] == b["curvature_error_rms_rad"]
    # The two integrators agree to their accuracy, and the table keeps the names as text.
    by = {(r["plant.mass_scale"], r["controller"], r["sim.integrator"]): r for r in outcome.rows}
    for mass in (0.8, 1.2):
        for ctrl in ("mpc", "pid"):
            np.testing.assert_allclose(
                by[mass, ctrl, "exprb43"]["curvature_error_rms_rad"],
                by[mass, ctrl, "dp5"]["curvature_error_rms_rad"],
                rtol=1e-3,
            )
    table = pq.read_table(tmp_path / "axis" / "table.parquet")
    assert table.schema.field("sim.integrator").type == pa.string()
    assert (tmp_path / "axis" / "table.csv").read_text().splitlines()[1].split(",")[3] == "dp5"
    assert (tmp_path / "axis" / "heatmap.png").stat().st_size > 0
    assert "sim.integrator=" in (tmp_path / "axis" / "summary.md").read_text()


def test_existing_journal_without_resume_is_exit_2(tmp_path, capsys):
    path = write_study(tmp_path, MC)
    out = tmp_path / "out"
    (out).mkdir()
    (out / sweep.JOURNAL_NAME).write_text('{"study": "x"}\n')
    assert main(["sweep", str(path), "--out", str(out), "--serial"]) == 2
    assert "pass --resume to continue that sweep or --force" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out), "--serial", "--resume"]) == 2
    assert "was written by a different study" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out), "--serial", "--force"]) == 0


def test_every_registered_torque_controller_runs(tmp_path):
    names = tuple(n for n in CONTROLLERS if "actuator" not in CONTROLLERS[n].tags)
    needs_limits = CONTROLLERS.names("needs-limits")
    assert "constrained-mpc" in needs_limits
    s = sweep.Study(
        controllers=names,
        t_final=0.02,
        physics_dt=2e-4,
        controller_settings={n: {"tau_min": -0.1, "tau_max": 0.1} for n in needs_limits},
    )
    s.check_buildable()
    outcome = sweep.run_study(s, tmp_path / "out", workers=0)
    assert [r["controller"] for r in outcome.rows] == list(names)
    assert [r["status"] for r in outcome.rows] == ["ok"] * len(names), outcome.rows
    by = {r["controller"]: r for r in outcome.rows}
    assert by["constrained-mpc"]["tau_max_abs_1"] <= 0.1 + 1e-12


def test_a_missing_dask_is_named_with_the_install_hint(monkeypatch):
    s = study(MC)
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(MissingDependencyError, match=r"pip install 'softmpc\[sweep\]'"):
        next(sweep.iter_rows(s, s.points(), workers=1))
    assert next(sweep.iter_rows(s, s.points()[:1], workers=0))["status"] == "ok"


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


# ---- what is refused before anything runs or is written ---------------------------------


def _journal(out, study_, *lines):
    out.mkdir(exist_ok=True)
    header = json.dumps({"study": study_.fingerprint(), "name": "tiny", "n_points": 8})
    (out / sweep.JOURNAL_NAME).write_text("\n".join([header, *lines]) + "\n")


def test_a_damaged_journal_is_refused_naming_the_line(tmp_path):
    s = study()
    out = tmp_path / "out"
    journal = out / sweep.JOURNAL_NAME
    out.mkdir()
    journal.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError, match=r"journal.jsonl: not a sweep journal \(not UTF-8 text\)"):
        sweep.run_study(s, out, workers=0, resume=True)
    journal.write_text('{"study": 5}\n')
    with pytest.raises(ConfigError, match=r"not a sweep journal \(bad first line\)"):
        sweep.run_study(s, out, workers=0, resume=True)
    row = {"index": 1, "controller": "pid", "status": "ok"}
    cases = {
        "[1, 2]": r"line 2: not a row \(a JSON list\)",
        json.dumps({**row, "index": 8}): r"line 2: index must be an integer in \[0, 8\), got 8",
        json.dumps({**row, "controller": "mpc"}): r"line 2: point 1 is run by 'pid', got 'mpc'",
        json.dumps(
            {**row, "status": "maybe"}
        ): r"line 2: status must be 'ok' or 'failed', got 'maybe'",
        "{not json": r"line 2: not JSON",
    }
    for line, message in cases.items():
        _journal(out, s, line, json.dumps(row))  # damaged before the last line: refused
        with pytest.raises(ConfigError, match=rf"journal.jsonl, {message}; the journal is damaged"):
            sweep.run_study(s, out, workers=0, resume=True)
    journal.unlink()
    journal.mkdir()
    with pytest.raises(InvalidParameterError, match=r"journal.jsonl is a folder, expected a file"):
        sweep.run_study(s, out, workers=0, force=True)
    assert sorted(p.name for p in out.iterdir()) == [sweep.JOURNAL_NAME]  # nothing written


def test_scheduler_addresses_are_checked_before_anything_is_written(tmp_path, capsys):
    for address, problem in (
        ("nonsense", "a host and a port are needed"),
        ("tcp://:8786", "a host and a port are needed"),
        ("tcp://127.0.0.1:99999", "the port must be an integer in 1-65535, got '99999'"),
        ("udp://127.0.0.1:8786", "unknown scheme 'udp'"),
    ):
        with pytest.raises(InvalidParameterError, match=re.escape(problem)):
            sweep.check_scheduler_address(address)
    assert sweep.check_scheduler_address("tcp://[::1]:8786") == "tcp://[::1]:8786"
    path = write_study(tmp_path, TINY)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--scheduler", "host-without-port"]) == 2
    assert "scheduler must be an address like tcp://HOST:PORT" in capsys.readouterr().err
    assert not out.exists()


def test_an_unreachable_scheduler_is_an_error_within_the_timeout(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep.runner, "CONNECT_TIMEOUT", 1.0)
    with socket.socket() as sock:  # a port nothing listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    out = tmp_path / "out"
    start = time.perf_counter()
    with pytest.raises(SoftMPCError, match=rf"no Dask scheduler answered at tcp://127.0.0.1:{port} "
                       r"within 1 s"):  # fmt: skip
        sweep.run_study(study(), out, scheduler=f"tcp://127.0.0.1:{port}")
    assert time.perf_counter() - start < 20.0
    assert not out.exists()  # the journal is opened only once the scheduler answered


def test_too_many_local_workers_are_refused_before_any_starts(tmp_path, capsys):
    path = write_study(tmp_path, TINY)
    start = time.perf_counter()
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1000"]) == 2
    assert time.perf_counter() - start < 10.0
    line = capsys.readouterr().err.strip()
    assert re.fullmatch(
        r"softmpc: error: workers = 1000 would start 1000 worker processes on \d+ cores \(about "
        r"[0-9.]+ GiB of memory\): a sweep's points are CPU-bound, so more than 2 per core only "
        r"cost memory and start-up time; give at most \d+ \(default: one per core\)",
        line,
    ), line
    assert sweep.check_workers(2, points=1) == 1  # never more workers than points
