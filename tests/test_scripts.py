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

import softmpc
from softmpc import tip_position
from softmpc.io.arm_file import load_arm

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "scripts" / "examples"
MODELS = ROOT / "models"
TIMEOUT = 300  # [s] generous: the machine may be shared; each script takes seconds
# Above the suite's 120 s: the script's own timeout ends it first (subprocess.run kills it).
pytestmark = pytest.mark.timeout(TIMEOUT + 60)


def _run(name: str, *args: str, codes: tuple[int, ...] = (0,)) -> str:
    """The script's stdout; it must exit with one of ``codes``, without a traceback."""
    return _process(name, *args, codes=codes).stdout


def _process(
    name: str, *args: str, codes: tuple[int, ...] = (0,)
) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / name), *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )
    assert proc.returncode in codes, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc


def test_every_example_is_tested() -> None:
    """A new example in scripts/examples/ must get a test here."""
    tested = {
        "custom_arm.py",
        "custom_controller.py",
        "gym_mpc_baseline.py",
        "hybrid_robot.py",
        "identification.py",
        "realtime_loop.py",
    }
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


def _line(stdout: str, prefix: str) -> str:
    """The rest of the one line of ``stdout`` that starts with ``prefix``."""
    lines = [line for line in stdout.splitlines() if line.startswith(prefix)]
    assert len(lines) == 1, stdout
    return lines[0][len(prefix) :].strip()


def _groups(pattern: str, text: str) -> tuple[str, ...]:
    """The groups of ``pattern`` matching the whole of ``text``."""
    found = re.fullmatch(pattern, text)
    assert found is not None, text
    return found.groups()


@pytest.mark.wall_clock
def test_realtime_loop_script(tmp_path: Path) -> None:
    """The paper's MPC at 500 Hz against the simulated device for 0.3 s. What holds on a
    busy machine: the run ends (every period, or a watchdog stop, which the script says and
    exits 3 for), its log holds a row per sample, and a run the supervisor never had to
    take over ends on the moving reference, within the device's noise, with the safe
    command confirmed. When the link hiccuped (the device thread or the loop descheduled)
    the supervisor's switches are printed and counted; the paper's MPC, near-deadbeat, does
    not tolerate a period of unpredicted delay (docs/hardware.md), so its error then is
    not bounded here."""
    from softmpc.cli.control import WATCHDOG_EXIT
    from softmpc.ident.data import load_records

    proc = _process("realtime_loop.py", "--out", str(tmp_path), codes=(0, WATCHDOG_EXIT))
    stdout = proc.stdout
    assert stdout.startswith(
        "paper's arm, the paper's MPC at 500 Hz against a simulated device on 127.0.0.1:"
    )
    summary, _ = json.JSONDecoder().raw_decode(stdout[stdout.index("{") :])
    records = load_records(tmp_path / "run.csv", softmpc.PAPER_ARM)
    # a row per sample the loop used (as in tests/realtime/test_realtime_runner.py's bound)
    assert sum(r.t.shape[0] for r in records) >= 0.8 * summary["received"] - summary["unlogged"]
    switches = len(re.findall(r"^event: supervisor at t = .* s: to the fallback", stdout, re.M))
    assert switches == summary["supervisor_switches"]
    if proc.returncode == WATCHDOG_EXIT:
        assert _line(stdout, "stopped:").startswith("watchdog: no valid measurement for 20")
        return
    assert "stopped:" not in stdout
    assert summary["periods"] == 150
    error = json.loads(_line(stdout, "final curvature error [rad]:"))
    assert len(error) == 2
    assert np.all(np.isfinite(error))
    if switches == 0:
        # the reference moved 0.075 and 0.105 rad; the MPC ends within 5 σ of the noise
        assert np.abs(error).max() < 5e-3
        assert _line(stdout, "safe command confirmed by the device:") == "True"
        assert summary["fallback_periods"] == 0
    else:
        assert summary["fallback_periods"] > 0


def test_identification_script(tmp_path: Path) -> None:
    """The fit recovers the true arm's stiffness and damping (within 5 %, the truth inside
    each 95 % interval), and the fitted arm's free simulation of the held-out chirp leaves
    only the noise (NRMSE within 1.2x the noise floor the script prints)."""
    stdout = _run("identification.py", "--out", str(tmp_path))
    assert stdout.startswith("paper's arm, stiffness x1.2 and damping x0.8: steps 2 s (fit)")
    truth = softmpc.PAPER_ARM.scaled(stiffness=1.2, damping=0.8)
    number = r"([-+0-9.e]+)"
    for name in ("stiffness", "damping"):
        for i, segment in enumerate(truth.segments):
            pattern = rf"truth {number}, fitted {number}, 95 % interval \[{number}, {number}\] .*"
            line = _line(stdout, f"{name}{i + 1}:")
            stated, value, low, high = (float(x) for x in _groups(pattern, line))
            np.testing.assert_allclose(stated, getattr(segment, name), rtol=1e-5)
            np.testing.assert_allclose(value, stated, rtol=0.05)
            assert low < stated < high
    for name in ("training", "held out"):
        line = _line(stdout, f"NRMSE {name}:")
        nrmse, floor = _groups(r"(\[.*\]) \(noise floor (\[.*\])\)", line)
        assert np.all(np.array(json.loads(nrmse)) < 1.2 * np.array(json.loads(floor)))
    fitted = load_arm(tmp_path / "fitted_arm.toml")
    np.testing.assert_allclose(fitted.stiffness, truth.stiffness, rtol=0.05)
    np.testing.assert_allclose(fitted.damping, truth.damping, rtol=0.05)
    assert (tmp_path / "steps.csv").is_file()
    assert (tmp_path / "chirp.csv").is_file()


def test_hybrid_robot_script(tmp_path: Path) -> None:
    """The Panda holds its pose while the finger reaches the ramp's first value; the printed
    world tip is the model's tip at the printed final q, and the result file holds the run."""
    from softmpc.sim.result import SimulationResult
    from softmpc.studies.hybrid import PANDA_READY, panda_finger

    stdout = _run("hybrid_robot.py", "--t-final", "0.2", "--out", str(tmp_path))
    assert stdout.startswith("Panda + the paper's finger, 11 coordinates, 0.2 s")
    error = np.array(json.loads(_line(stdout, "finger final error [rad]:")))
    assert np.abs(error).max() < 2e-3  # from straight to 0.1 rad in 0.2 s
    assert float(_line(stdout, "rigid joints' largest drift from the pose:")) < 0.01
    q = np.array(json.loads(_line(stdout, "final q:")))
    np.testing.assert_allclose(q[:9], PANDA_READY, atol=0.01)
    tip = np.array(json.loads(_line(stdout, "final tip in the world [m]:")))
    np.testing.assert_allclose(tip, panda_finger().tip_positions(q)[0], atol=1e-12)
    result = SimulationResult.load_npz(tmp_path / "hybrid.npz")
    assert result.tip_world is not None
    np.testing.assert_allclose(result.q[-1], q, rtol=1e-15)
    np.testing.assert_allclose(result.tip_world[-1], tip, atol=1e-12)
