"""The example scripts (scripts/examples/) run (short simulated times) and print what they
promise; every example is run here."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from softmpc import tip_position
from softmpc.io.arm_file import load_arm

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "scripts" / "examples"
MODELS = ROOT / "models"
TIMEOUT = 300  # [s] generous: the machine may be shared; each script takes seconds
# Above the suite's 120 s: the script's own timeout ends it first (subprocess.run kills it).
pytestmark = pytest.mark.timeout(TIMEOUT + 60)


def _run(name: str, *args: str) -> str:
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / name), *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc.stdout


def test_every_example_is_tested() -> None:
    """A new example in scripts/examples/ must get a test here."""
    tested = {"custom_arm.py", "custom_controller.py", "gym_mpc_baseline.py"}
    assert {p.name for p in SCRIPTS.glob("*.py")} == tested


@pytest.mark.parametrize("controller", ["mpc", "pid"])
def test_custom_arm_script(controller: str) -> None:
    stdout = _run("custom_arm.py", "--controller", controller, "--t-final", "0.12")
    assert stdout.startswith(f"3-segment arm, {controller}, 0.12 s")
    metrics = json.loads(stdout[stdout.index("{") :])
    assert len(metrics["curvature_error_final_rad"]) == 3
    assert len(metrics["tau_max_abs"]) == 3
    # The script's arm is models/three_segment_arm.toml; at t = 0.12 s its reference has
    # ramped every segment to 0.3 · (0.12 − 0.1) / 0.5 = 0.012 rad. The printed tip error
    # is the distance of the printed tip from that reference's tip (both to 0.001 mm).
    arm = load_arm(MODELS / "three_segment_arm.toml")
    tip_ref = tip_position(np.full(3, 0.012), arm) * 1e3
    tip_line = next(line for line in stdout.splitlines() if line.startswith("final tip [mm]:"))
    tip = np.array(json.loads(tip_line.split(":", 1)[1]))
    np.testing.assert_allclose(metrics["tip_error_final_mm"], np.abs(tip - tip_ref), atol=1.5e-3)
    assert metrics["tip_error_final_mm"][0] > 0.0  # the arm lags a moving reference


def test_custom_controller_script() -> None:
    stdout = _run("custom_controller.py", "--t-final", "0.05")
    lines = stdout.strip().splitlines()
    assert lines[0] == "paper's arm, ramp reference eq. (50), 0.05 s"
    assert lines[1].strip().startswith("PD + gravity compensation: final curvature error [")
    assert lines[2].strip().startswith("PID (paper): final curvature error [")
    for line in lines[1:]:
        groups = re.findall(r"\[([^\]]*)\]", line)
        values = [float(x) for group in groups for x in group.split(",")]
        assert len(values) == 4  # two curvature errors [rad], two tip errors [mm]
        assert all(np.isfinite(values))


def test_gym_mpc_baseline_script() -> None:
    pytest.importorskip("gymnasium", reason="pip install 'softmpc[gym]'")
    stdout = _run("gym_mpc_baseline.py", "--episodes", "2", "--episode-time", "0.3")
    lines = stdout.strip().splitlines()
    assert lines[0].startswith("softmpc/SoftArm-v0, paper's arm and ramp, |tau| <= 0.1 N·m")
    returns = {}
    for line in lines[1:]:
        name, rest = line.split(": mean return ")
        mean, episodes = rest.split(" ", 1)
        values = [float(v) for v in episodes.strip("[]").split(",")]
        assert len(values) == 2
        np.testing.assert_allclose(float(mean), np.mean(values), rtol=2e-3)
        returns[name] = float(mean)
    assert list(returns) == [
        "paper's MPC, constrained to the Box",
        "paper's MPC, unconstrained, clipped",
        "gravity + elastic feed-forward",
        "random actions",
    ]
    assert all(r < 0.0 for r in returns.values())  # every reward is minus a squared error
    # The MPC that knows the Box tracks best; the random actions worst.
    best = returns["paper's MPC, constrained to the Box"]
    assert best == max(returns.values())
    assert returns["random actions"] == min(returns.values())
