"""softmpc excite and softmpc fit through main([...]): files, reports, one-line errors."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import error_line

import softmpc
from softmpc.cli.app import main
from softmpc.io.arm_file import save_arm

TRUE = softmpc.PAPER_ARM.scaled(stiffness=1.25, damping=0.8, mass=1.1)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("ident")
    save_arm(TRUE, folder / "true.toml")
    save_arm(softmpc.PAPER_ARM, folder / "nominal.toml")
    for signal, name in (("steps", "steps.csv"), ("multisine", "multi.npz")):
        code = main(
            [
                "excite",
                "--arm",
                str(folder / "true.toml"),
                "--signal",
                signal,
                "--t-final",
                "1.5",
                "--seed",
                "4",
                "--out",
                str(folder / name),
            ]
        )
        assert code == 0
    return folder


def test_excite_then_fit_writes_every_output(
    files: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = files / "fit"
    code = main(
        [
            "fit",
            str(files / "steps.csv"),
            str(files / "multi.npz"),
            "--arm",
            str(files / "nominal.toml"),
            "--fit",
            "stiffness:shared,damping:shared",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "| stiffness:shared |" in printed
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["fitted_arm.toml", "fit.json", "report.md", "fit.png", "report.html"]
    )
    arm = softmpc.load_arm(out / "fitted_arm.toml")
    summary = json.loads((out / "fit.json").read_text())
    factor = summary["parameters"]["stiffness:shared"]["value"]
    assert abs(arm.segments[0].stiffness - factor * 0.068) < 1e-12
    assert set(summary) >= {"parameters", "correlation", "nrmse", "cost", "evaluations", "time"}
    assert summary["nrmse"]["validation"]
    assert summary["data"] == ["steps.csv", "multi.npz"]
    page = (out / "report.html").read_text()
    assert "data:image/png;base64," in page
    assert 'src="http' not in page
    assert "![fit](fit.png)" in (out / "report.md").read_text()
    # The fitted arm runs with every command.
    assert (
        main(
            [
                "run",
                "--arm",
                str(out / "fitted_arm.toml"),
                "--scenario",
                "ramp",
                "--controller",
                "pid",
                "--t-final",
                "0.05",
            ]
        )
        == 0
    )


def test_existing_out_is_refused_before_fitting(
    files: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = files / "taken"
    out.mkdir()
    code = main(
        [
            "fit",
            str(files / "steps.csv"),
            "--arm",
            str(files / "nominal.toml"),
            "--fit",
            "stiffness:shared",
            "--out",
            str(out),
        ]
    )
    assert code == 2
    assert "exists already" in error_line(capsys)
    assert list(out.iterdir()) == []


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--fit", "stifness"], "did you mean 'stiffness'"),
        (["--fit", "mass", "--bound", "mass=0.5:1"], "exclude its initial guess"),
        (["--fit", "stiffness", "--max-evaluations", "1"], "did not converge"),
    ],
)
def test_bad_fits_exit_2_with_one_line_and_write_nothing(
    files: Path, capsys: pytest.CaptureFixture[str], extra: list[str], match: str
) -> None:
    out = files / "never"
    code = main(
        [
            "fit",
            str(files / "steps.csv"),
            "--arm",
            str(files / "nominal.toml"),
            "--out",
            str(out),
            *extra,
        ]
    )
    assert code == 2
    assert match in error_line(capsys)
    assert not out.exists()
    assert not list(files.glob(".never*"))


def test_bad_data_file_exits_2(
    files: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q1,tau1\n0,0,0\n")
    assert main(["fit", str(bad), "--arm", str(files / "nominal.toml")]) == 2
    assert "missing column(s) q2" in error_line(capsys)


def test_excite_refuses_a_bad_suffix_and_an_existing_file(
    files: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["excite", "--out", str(files / "data.txt")]) == 2
    assert ".csv or .npz" in error_line(capsys)
    assert main(["excite", "--out", str(files / "steps.csv")]) == 2
    assert "exists already" in error_line(capsys)


def _fit(files: Path, *extra: str) -> int:
    return main(["fit", str(files / "steps.csv"), "--arm", str(files / "nominal.toml"), *extra])


def test_report_gives_the_initial_states_and_the_consistency_check(
    files: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "fit"
    assert (
        _fit(files, "--fit", "stiffness:shared", "--initial-state", "rest", "--out", str(out)) == 0
    )
    printed = capsys.readouterr().out
    assert "Consistency: training residual RMS" in printed
    assert "initial states: rest" in printed
    summary = json.loads((out / "fit.json").read_text())
    assert summary["initial_state"]["mode"] == "rest"
    assert summary["initial_state"]["stretches"][0]["dq0"] == [0.0, 0.0]
    assert set(summary["consistency"]) >= {"reliable", "noise", "rms_residual", "ratio", "notes"}
    assert summary["reliable"] == summary["consistency"]["reliable"]
    assert "Consistency:" in (out / "report.html").read_text()


def test_an_output_folder_that_holds_an_input_is_refused_and_the_data_survive(
    files: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``softmpc fit DIR/run.csv --out DIR --force`` would replace DIR, deleting the data."""
    folder = tmp_path / "DIR"
    folder.mkdir()
    data = folder / "run.csv"
    data.write_bytes((files / "steps.csv").read_bytes())
    arm = str(files / "nominal.toml")
    for out in (folder, tmp_path):
        code = main(["fit", str(data), "--arm", arm, "--out", str(out), "--force"])
        assert code == 2
        assert "contains the input" in error_line(capsys)
    assert data.read_bytes() == (files / "steps.csv").read_bytes()
    assert sorted(p.name for p in folder.iterdir()) == ["run.csv"]


@pytest.mark.parametrize(
    ("out", "match"),
    [("", "--out: expected a path, got ''"), (".", "is the working folder or a folder above it")],
)
def test_an_empty_or_working_output_folder_is_refused(
    files: Path, capsys: pytest.CaptureFixture[str], out: str, match: str
) -> None:
    assert _fit(files, "--fit", "stiffness:shared", "--out", out, "--force") == 2
    assert match in error_line(capsys)


def test_an_output_that_cannot_be_written_is_refused_before_the_fit(
    files: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    start = time.perf_counter()
    assert _fit(files, "--fit", "stiffness,damping,mass", "--out", str(blocker / "fit")) == 2
    assert "is not a folder" in error_line(capsys)
    assert _fit(files, "--fit", "stiffness:shared", "--out", str(blocker), "--force") == 2
    assert "exists and is a file, expected a folder" in error_line(capsys)
    assert time.perf_counter() - start < 10.0  # refused up front, not after a fit
    assert blocker.read_text() == "not a folder"


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--seed", "-1"], "argument --seed: expected an integer >= 0, got '-1'"),
        (["--workers", "1000"], "workers must be at most the machine's"),
        (["--workers", "0"], "workers must be an integer >= 1, got 0"),
        (["--max-wall-time", "0"], "argument --max-wall-time: expected a finite number > 0"),
        (["--initial-state", "guess"], "argument --initial-state: invalid choice: 'guess'"),
    ],
)
def test_bad_options_exit_2_with_one_line(
    files: Path, capsys: pytest.CaptureFixture[str], extra: list[str], match: str
) -> None:
    assert _fit(files, "--fit", "stiffness:shared", *extra) == 2
    assert match in error_line(capsys)


def test_a_fit_over_its_wall_time_budget_stops_with_one_line(
    files: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    assert _fit(files, "--max-wall-time", "0.05", "--out", str(out)) == 2
    assert "max_wall_time" in error_line(capsys)
    assert not out.exists()


def test_excite_starts_with_a_step_without_fade_in_and_refuses_a_negative_seed(
    files: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "step.csv"
    code = main(
        [
            "excite",
            "--signal",
            "multisine",
            "--fade-in",
            "0",
            "--offset",
            "0.25",
            "--t-final",
            "0.2",
            "--controller",
            "pid",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    header, first = out.read_text().splitlines()[:2]
    row = dict(zip(header.split(","), first.split(","), strict=True))
    np.testing.assert_allclose([float(row["q_ref1"]), float(row["q_ref2"])], 0.25)
    assert main(["excite", "--seed", "-1", "--out", str(tmp_path / "x.csv")]) == 2
    assert "expected an integer >= 0" in error_line(capsys)
    assert main(["excite", "--out", str(out / "x.csv")]) == 2  # below a file
    assert "is not a folder" in error_line(capsys)


@pytest.mark.filterwarnings("ignore::softmpc.errors.ConsistencyWarning")  # one of six fitted
def test_an_unbounded_interval_is_reported_as_not_identifiable(files: Path, tmp_path: Path) -> None:
    """A standard error so large that exp(1.96 σ) overflows is "not identifiable" in the
    report and null in fit.json, never a crash after the fit has run."""
    from softmpc.ident import fit
    from softmpc.ident.report import write_fit
    from softmpc.ident.uncertainty import interval

    result = fit(str(files / "steps.csv"), softmpc.PAPER_ARM, ("stiffness:shared",))
    value = result.values["stiffness:shared"]
    stderr, bounds = interval(value, 1e3, log=True)
    wide = dataclasses.replace(
        result,
        stderr={"stiffness:shared": stderr},
        intervals={"stiffness:shared": bounds},
    )
    write_fit(wide, tmp_path / "out", data=["steps.csv"])
    summary = json.loads((tmp_path / "out" / "fit.json").read_text())
    assert summary["parameters"]["stiffness:shared"]["ci95"] == [0.0, None]
    assert "| stiffness:shared |" in (tmp_path / "out" / "report.md").read_text()
    unbounded = dataclasses.replace(wide, stderr={"stiffness:shared": math.inf})
    write_fit(unbounded, tmp_path / "out2", data=["steps.csv"])
    row = next(
        line
        for line in (tmp_path / "out2" / "report.md").read_text().splitlines()
        if line.startswith("| stiffness:shared |")
    )
    assert "not identifiable" in row
    assert "inf (unbounded)" in row
