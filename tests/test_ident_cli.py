"""softmpc excite and softmpc fit through main([...]): files, reports, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import softmpc
from softmpc.cli.app import main
from softmpc.io.arm_file import save_arm

TRUE = softmpc.PAPER_ARM.scaled(stiffness=1.25, damping=0.8, mass=1.1)


def _error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "internal error" not in lines[0]
    assert "Traceback" not in err
    return lines[0]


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
    assert "exists already" in _error_line(capsys)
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
    assert match in _error_line(capsys)
    assert not out.exists()
    assert not list(files.glob(".never*"))


def test_bad_data_file_exits_2(
    files: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q1,tau1\n0,0,0\n")
    assert main(["fit", str(bad), "--arm", str(files / "nominal.toml")]) == 2
    assert "missing column(s) q2" in _error_line(capsys)


def test_excite_refuses_a_bad_suffix_and_an_existing_file(
    files: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["excite", "--out", str(files / "data.txt")]) == 2
    assert ".csv or .npz" in _error_line(capsys)
    assert main(["excite", "--out", str(files / "steps.csv")]) == 2
    assert "exists already" in _error_line(capsys)
