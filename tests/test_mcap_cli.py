"""The command line's MCAP and Foxglove options through main([...]): --mcap on run, control
and reproduce, fit from MCAP files and bags, view of a recording and --foxglove."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("rosbags")

import softmpc
from softmpc.cli import main
from softmpc.io.mcap_log import read_recording, read_result
from softmpc.sim.result import SimulationResult

ARM = softmpc.PAPER_ARM


def _error_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The one line a refused command printed on stderr."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("softmpc: error: ")
    return lines[0]


# ---- softmpc run --mcap -------------------------------------------------------------------


def test_run_writes_the_run_it_saves(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--scenario", "sine", "--controller", "pid", "--t-final", "0.05",
            "--out", str(tmp_path / "out"), "--mcap", str(tmp_path / "run.mcap")]  # fmt: skip
    assert main(argv) == 0
    assert f"wrote {tmp_path / 'run.mcap'}" in capsys.readouterr().out
    saved = SimulationResult.load_npz(tmp_path / "out" / "sine_pid.npz")
    back = read_result(tmp_path / "run.mcap")
    for name in ("q", "dq", "q_ref", "tau", "tip", "tip_ref", "controller_time"):
        np.testing.assert_array_equal(getattr(back, name), getattr(saved, name), err_msg=name)
    settings = read_recording(tmp_path / "run.mcap").settings
    assert (settings["scenario"], settings["controller"]) == ("sine", "pid")
    # an existing file is refused before simulating, and kept
    before = (tmp_path / "run.mcap").read_bytes()
    assert main(["run", "--scenario", "ramp", "--controller", "pid", "--t-final", "0.05",
                 "--mcap", str(tmp_path / "run.mcap")]) == 2  # fmt: skip
    assert "run.mcap exists already" in _error_line(capsys)
    assert (tmp_path / "run.mcap").read_bytes() == before
