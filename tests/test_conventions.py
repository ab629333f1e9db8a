"""Where users already are: ``python -m softmpc``, ``--version``, pandas, ``run --video``."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import softmpc
from softmpc.cli import main
from softmpc.errors import MissingDependencyError
from softmpc.model.actuators import PressureLag
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.references import paper_ramp


def _cli(*argv: str, module: bool) -> subprocess.CompletedProcess[str]:
    if module:
        command = [sys.executable, "-m", "softmpc", *argv]
    else:
        script = shutil.which("softmpc")
        if script is None:
            pytest.skip("the softmpc script is not on PATH (pip install softmpc installs it)")
        command = [script, *argv]
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.parametrize("argv", [("--version",), ("--help",), ("urdf", "--arm", "nope.toml")])
def test_python_m_softmpc_is_the_softmpc_command(argv: tuple[str, ...]) -> None:
    by_module = _cli(*argv, module=True)
    by_script = _cli(*argv, module=False)
    assert (by_module.returncode, by_module.stdout, by_module.stderr) == (
        by_script.returncode,
        by_script.stdout,
        by_script.stderr,
    )


def test_version_is_the_package_version() -> None:
    done = _cli("--version", module=True)
    assert done.returncode == 0
    assert done.stdout.strip() == f"softmpc {softmpc.__version__}"


class _ConstantPressure:
    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.full(2, 2e4)  # [Pa]

    def reset(self) -> None:
        pass


def _actuated_result() -> softmpc.SimulationResult:
    dyn = CurvatureDynamics(softmpc.PAPER_ARM)
    plant = Plant(dyn, PressureLag(gain=1e-6, p_max=150e3, tau_up=0.03, tau_down=0.05))
    return softmpc.simulate(plant, _ConstantPressure(), paper_ramp, 0.02)


def test_to_dataframe_has_the_csv_columns_and_values(tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas")
    result = _actuated_result()
    frame = result.to_dataframe()
    from_csv = pd.read_csv(result.save_csv(tmp_path / "run.csv"))
    assert list(frame.columns) == list(from_csv.columns)
    assert "z1" in frame.columns
    assert "u2" in frame.columns
    np.testing.assert_allclose(frame.to_numpy(), from_csv.to_numpy(), rtol=1e-15, equal_nan=True)
    np.testing.assert_allclose(frame["q2"], result.q[:, 1], rtol=0, atol=0)
    assert np.isnan(frame["controller_time"].iloc[-1])
    assert len(frame) == result.t.shape[0]


def test_to_dataframe_without_pandas_names_the_install(monkeypatch: pytest.MonkeyPatch) -> None:
    result = _actuated_result()
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(MissingDependencyError, match="pip install pandas"):
        result.to_dataframe()


def test_run_writes_a_video(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gif = tmp_path / "run.gif"
    argv = ["run", "--scenario", "ramp", "--controller", "mpc", "--t-final", "0.2"]
    video = ["--video", str(gif), "--video-renderer", "matplotlib"]
    assert main([*argv, *video]) == 0
    assert f"wrote {gif}" in capsys.readouterr().out
    with Image.open(gif) as image:
        assert image.n_frames == 7  # ceil(0.2 s x 30 fps) + 1
        assert image.size == (640, 480)
    assert main([*argv, *video]) == 2  # refused before simulating: it exists
    assert "--force" in capsys.readouterr().err
    assert main([*argv, *video, "--force"]) == 0
