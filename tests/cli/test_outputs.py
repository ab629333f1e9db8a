"""Outputs checked before the work (softmpc._atomic.check_outputs, softmpc.cli.options):
the working folder, existing outputs, kinds, unwritable folders, long names, outputs that
collide with each other or with an input; and the shared option helpers."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import pytest
from cli_helpers import error_line

from softmpc._atomic import Output, check_output, check_outputs, staged_directory, staged_file
from softmpc.cli import main
from softmpc.cli.options import (
    add_controller_option,
    add_output_option,
    non_negative_int,
    output_path,
    port_number,
)
from softmpc.controllers import CONTROLLERS
from softmpc.errors import InvalidParameterError, OutputExistsError

MODELS = Path(__file__).resolve().parents[2] / "models"


def _entries(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# ---- check_output ------------------------------------------------------------------------


@pytest.mark.parametrize("dest", [".", "..", "/"])
def test_the_working_folder_and_those_above_it_are_refused(
    dest: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InvalidParameterError, match=r"is the working folder or a folder above it"):
        check_output(dest, kind="folder", force=True)
    with pytest.raises(InvalidParameterError, match=r"is the working folder or a folder above it"):
        with staged_directory(dest, force=True):
            pass
    assert _entries(tmp_path) == []


def test_an_existing_output_needs_force_and_its_kind(tmp_path: Path) -> None:
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "folder").mkdir()
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(OutputExistsError, match=r"output file .*file\.txt exists already"):
        check_output(tmp_path / "file.txt", kind="file")
    assert check_output(tmp_path / "file.txt", kind="file", force=True) == tmp_path / "file.txt"
    with pytest.raises(InvalidParameterError, match=r"exists and is a file, expected a folder"):
        check_output(tmp_path / "file.txt", kind="folder", force=True)
    with pytest.raises(InvalidParameterError, match=r"exists and is a folder, expected a file"):
        check_output(tmp_path / "folder", kind="file", force=True)
    with pytest.raises(InvalidParameterError, match=r"is not a regular file or folder"):
        check_output(tmp_path / "fifo", kind="file", force=True)
    with pytest.raises(InvalidParameterError, match=r"is not a regular file or folder"):
        with staged_file(tmp_path / "fifo"):
            pass
    # A folder written into may exist; a file there may not.
    assert check_output(tmp_path / "folder", kind="folder", replace=False) == tmp_path / "folder"
    with pytest.raises(InvalidParameterError, match=r"is not a folder, expected a folder"):
        check_output(tmp_path / "file.txt", kind="folder", replace=False)


def test_an_output_that_cannot_be_written_is_refused_and_nothing_is_left(tmp_path: Path) -> None:
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(
        InvalidParameterError, match=r"cannot write out .*file\.txt is not a folder"
    ):
        check_output(tmp_path / "file.txt" / "sub" / "x.csv", kind="file", label="out")
    with pytest.raises(InvalidParameterError, match=r"cannot write output folder /proc/no/x: "):
        check_output("/proc/no/x", kind="folder")
    long = tmp_path / ("a" * 300)
    with pytest.raises(InvalidParameterError, match=r"is 300 bytes, the file system takes at most"):
        check_output(long, kind="file")
    # The staged file's temporary name is longer than its own: that must fit too.
    with pytest.raises(InvalidParameterError, match=r"the file system takes at most 237"):
        check_output(tmp_path / ("b" * 240), kind="file")
    check_output(tmp_path / "new" / "deeper" / "x.csv", kind="file")
    assert _entries(tmp_path) == ["file.txt"]  # the probe left nothing, created no folder


def test_outputs_must_not_collide_with_each_other_or_an_input(tmp_path: Path) -> None:
    arm = tmp_path / "arm.toml"
    arm.write_text("x")
    (tmp_path / "link.toml").symlink_to(arm)
    gif = tmp_path / "x.gif"
    with pytest.raises(InvalidParameterError, match=r"--html and --video both name .*x\.gif"):
        check_outputs([Output(gif, "file", "--html"), Output(gif, "file", "--video")])
    with pytest.raises(InvalidParameterError, match=r"--html .*out/r\.html is inside --out"):
        check_outputs(
            [
                Output(tmp_path / "out", "folder", "--out"),
                Output(tmp_path / "out/r.html", "file", "--html"),
            ]
        )
    with pytest.raises(InvalidParameterError, match=r"--out .*out/deep is inside --html .*a file"):
        check_outputs(
            [
                Output(tmp_path / "out", "file", "--html"),
                Output(tmp_path / "out/deep", "folder", "--out"),
            ]
        )
    inputs = [("--arm", arm)]
    with pytest.raises(InvalidParameterError, match=r"--out .*link\.toml is the input --arm"):
        check_outputs([Output(tmp_path / "link.toml", "file", "--out")], force=True, inputs=inputs)
    with pytest.raises(
        InvalidParameterError, match=r"--out .* contains the input --arm .*arm\.toml"
    ):
        check_outputs([Output(tmp_path, "folder", "--out")], force=True, inputs=inputs)
    # An input that does not exist is not compared; distinct outputs pass.
    check_outputs(
        [Output(tmp_path / "a.gif", "file", "--video"), Output(tmp_path / "b", "folder", "--out")],
        inputs=[("--arm", tmp_path / "b" / "missing.toml")],
    )
    assert arm.read_text() == "x"


# ---- the option helpers ------------------------------------------------------------------


def test_the_option_helpers_define_each_option_once() -> None:
    parser = argparse.ArgumentParser()
    add_output_option(parser, "--out", kind="folder", help="h")
    add_output_option(parser, "--html", kind="file", help="h")
    add_controller_option(parser)
    forced = [a for a in parser._actions if a.dest == "force"]  # one --force for both
    assert len(forced) == 1
    assert (
        forced[0].help == "replace an existing --out or --html (only once the new one is complete)"
    )
    args = parser.parse_args(["--controller", "pid", "--out", "x"])
    assert (args.controller, args.out, args.force) == ("pid", Path("x"), False)
    assert [a.choices for a in parser._actions if a.dest == "controller"] == [sorted(CONTROLLERS)]
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected a path, got ''"):
        output_path("")
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected an integer >= 0, got '-1'"):
        non_negative_int("-1")
    assert non_negative_int("10000000000000000000000") == 10**22
    with pytest.raises(
        argparse.ArgumentTypeError, match=r"expected a port in 0-65535, got '70000'"
    ):
        port_number("70000")
    assert port_number("0") == 0


# ---- every command checks its outputs before the work ------------------------------------


def test_run_refuses_two_outputs_on_one_file_before_simulating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["run", "--scenario", "ramp", "--controller", "mpc", "--t-final", "3"]
    start = time.perf_counter()
    assert main([*argv, "--html", "x.gif", "--video", "x.gif"]) == 2
    assert time.perf_counter() - start < 10.0  # a 3 s MPC run did not happen first
    assert error_line(capsys) == (
        "softmpc: error: --html and --video both name x.gif: give each output its own path"
    )
    assert main([*argv, "--out", "", "--force"]) == 2
    assert "argument --out: expected a path, got ''" in error_line(capsys)
    assert main([*argv, "--out", ".", "--force"]) == 2
    assert "--out '.' is the working folder or a folder above it" in error_line(capsys)
    assert _entries(tmp_path) == []


def test_an_output_that_is_or_holds_an_input_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arm = tmp_path / "arm.toml"
    arm.write_bytes((MODELS / "paper_arm.toml").read_bytes())
    assert main(["urdf", "--arm", str(arm), "--out", str(arm), "--force"]) == 2
    assert error_line(capsys) == (
        f"softmpc: error: --out {arm} is the input --arm {arm}; writing the output there would "
        "lose it: write the output elsewhere"
    )
    argv = ["run", "--arm", str(arm), "--scenario", "ramp", "--controller", "pid"]
    assert main([*argv, "--t-final", "0.01", "--out", str(tmp_path), "--force"]) == 2
    assert "contains the input --arm" in error_line(capsys)
    assert arm.read_bytes() == (MODELS / "paper_arm.toml").read_bytes()


def test_bench_and_sweep_check_their_outputs_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    existing = tmp_path / "bench.json"
    existing.write_text("{}")
    assert main(["bench", "--quick", "--out", str(existing)]) == 2  # before any measurement
    assert error_line(capsys) == (
        f"softmpc: error: --out {existing} exists already; refusing to overwrite it (use --force "
        "to replace it)"
    )
    study = tmp_path / "study.toml"
    study.write_text('[study]\ncontrollers = ["pid"]\nt_final = 0.01\n')
    assert main(["sweep", str(study), "--serial", "--out", str(existing)]) == 2
    assert error_line(capsys) == (
        f"softmpc: error: --out {existing} exists and is not a folder, expected a folder to "
        "write into"
    )
    assert main(["sweep", str(study), "--serial", "--out", str(tmp_path)]) == 2
    assert "contains the input study file" in error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench.json", "study.toml"]


def test_excite_names_its_controllers(capsys: pytest.CaptureFixture[str]) -> None:
    """--controller was a free string in excite; it is the shared option with its choices."""
    assert main(["excite", "--controller", "lqr", "--out", "x.csv"]) == 2
    line = error_line(capsys)
    assert line.startswith("softmpc excite: error: argument --controller: invalid choice: 'lqr'")
    assert "'pid'" in line
