"""Issue 23's runs: `softmpc device-sim` in its own process and `softmpc control` against
it, the paper's MPC on the ramp from the straight pose at 1 kHz.

Before the device held its rate, 2 of 6 such runs diverged at the start (its
error-controlled integration overran 13 of its first 16 periods, the MPC saw a delay of up
to 20 periods, and its loop, unstable with one period of delay, drove the arm to
dq = 10⁴ rad/s). These tests run the command several times, freeze the device for 30 ms
mid-run, and compare the device's first periods with its steady state (each device
process prints its period times as a JSON line when it stops). The 20 runs of the issue
are a slow test here and ``scripts/tools/realtime_bench.py repeat``.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from processes import stop_process

import softmpc
from softmpc.cli.app import main
from softmpc.cli.control import WATCHDOG_EXIT
from softmpc.ident.data import load_records

pytestmark = [
    pytest.mark.wall_clock,
    pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning"),
]

FIRST_FACTOR = 4.0
"""The device's first periods may be at most this much slower than its steady state (the
median of the first 16 periods' work over the steady median, wall and CPU time). The
error-controlled device this guards against measured 8.2; the fixed-step device 1.03 under
the real-time scheduler, and 0.7-3.4 at ordinary priority on a 2-core virtual machine,
where the ratio of two medians of a tenth of a millisecond moves with the host
(docs/hardware.md)."""

DIVERGED = 0.5
"""|q - q_ref| beyond this anywhere [rad] is a divergence (the ramp's first step is 0.1 rad)."""

COMMAND = ["--controller", "mpc", "--scenario", "ramp", "--t-final", "2", "--rate", "1000"]
"""The issue's command line (without --device and --log)."""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@dataclass
class Run:
    """One `softmpc control` against a `softmpc device-sim` process."""

    code: int
    err: str
    log: Path
    device: dict[str, Any]
    device_err: str

    def error_max(self) -> float:
        """The largest |q - q_ref| of the log [rad] (inf when the log has no row)."""
        lines = [line for line in self.log.read_text(encoding="utf-8").splitlines() if line]
        table = [line.split(",") for line in lines if not line.startswith("#")]
        header, rows = table[0], np.array(table[1:], dtype=float).reshape(-1, len(table[0]))
        if not len(rows):
            return np.inf
        q = rows[:, [header.index("q1"), header.index("q2")]]
        q_ref = rows[:, [header.index("q_ref1"), header.index("q_ref2")]]
        return float(np.abs(q - q_ref).max())

    def diverged(self) -> bool:
        """The device's plant stopped, or the arm left the reference by more than DIVERGED."""
        return "plant stopped" in self.device_err or self.error_max() > DIVERGED


def _device(port: int, *options: str) -> subprocess.Popen[str]:
    # `python -m` puts its working folder first on sys.path: the folder holding the softmpc
    # package this test imports, so the device serves the same package, at the same speed.
    beside = Path(softmpc.__file__).resolve().parents[1]
    device = subprocess.Popen(
        [sys.executable, "-m", "softmpc", "device-sim", "--port", str(port), *options],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=beside,
    )  # fmt: skip
    assert device.stdout is not None
    assert device.stdout.readline().startswith("serving")
    return device


def _stop(device: subprocess.Popen[str]) -> tuple[dict[str, Any], str]:
    """SIGTERM (the device prints its counters and period times), then its JSON summary."""
    out, err = stop_process(device)
    summaries = [line for line in out.splitlines() if line.startswith("{")]
    return (json.loads(summaries[-1]) if summaries else {}), err


def _runs(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    count: int,
    device_options=(),
    control_options=(),
) -> list[Run]:
    """``count`` runs of the issue's command, each against a fresh device process."""
    runs = []
    for i in range(count):
        port = _free_port()
        device = _device(port, *device_options)
        log = tmp_path / f"run{i}.csv"
        try:
            code = main(["control", "--device", f"udp://127.0.0.1:{port}", *COMMAND, "--log",
                         str(log), *control_options])  # fmt: skip
        finally:
            summary, device_err = _stop(device)
        runs.append(Run(code, capsys.readouterr().err, log, summary, device_err))
    return runs


def _check_runs(runs: list[Run]) -> None:
    stops = [r.err for r in runs if r.code != 0]
    diverged = [i for i, r in enumerate(runs) if r.diverged()]
    assert stops == [], f"{len(stops)} of {len(runs)} runs stopped: {stops[:1]}"
    assert diverged == [], f"runs {diverged} diverged"
    for run in runs:  # the paper's MPC ends the ramp's 2 s 1.1 mrad behind it (the device's q)
        final = load_records(run.log, softmpc.PAPER_ARM)[-1]
        q_ref = np.asarray(softmpc.paper_ramp(final.t[-1]))
        np.testing.assert_allclose(final.q[-1], q_ref, atol=3e-3)


@pytest.mark.timeout(120)
def test_the_issue_command_from_straight_neither_stops_nor_diverges(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Three runs in a row of the issue's command: each completes (exit 0), none diverges,
    each ends the ramp within 3 mrad of it; and the device's first periods are as fast as
    its steady state (median of the first 16 within FIRST_FACTOR of the steady median)."""
    runs = _runs(tmp_path, capsys, 3)
    _check_runs(runs)
    for run in runs:
        times = run.device["period_times"]
        assert times["periods"] >= 2000
        assert times["first_factor"] <= FIRST_FACTOR, times
        assert times["cpu_first_factor"] <= FIRST_FACTOR, times
        assert times["steady_ms_median"] < 0.5  # of the 1 ms period


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_twenty_runs_of_the_issue_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The issue's acceptance: 20 consecutive runs, 0 watchdog stops, 0 divergences."""
    _check_runs(_runs(tmp_path, capsys, 20))


@pytest.mark.timeout(120)
def test_a_30_ms_stall_at_half_a_second_stops_safely_or_completes_and_never_diverges(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`device-sim --stall 0.03@0.5`: the supervisor hands the command to the static hold
    within 5 silent periods; with the default watchdog (20 periods, shorter than the stall)
    the run stops with the safe command, which the device confirms when it resumes; with
    `--watchdog 50` the run completes and the controller gets the command back. Neither
    diverges."""
    stall = ("--stall", "0.03@0.5")
    stopped, completed = (
        _runs(tmp_path / name, capsys, 1, stall, watchdog)[0]
        for name, watchdog in (("default", ()), ("longer", ("--watchdog", "50")))
    )
    assert stopped.code == WATCHDOG_EXIT
    assert "supervisor at t = 0.50" in stopped.err
    assert "to the fallback: no sample for 5" in stopped.err
    assert "watchdog: no valid measurement for 20 periods" in stopped.err
    assert "the device confirmed the safe command [0.0, 0.0]" in stopped.err
    assert completed.code == 0
    assert "back to the controller after 100 healthy periods" in completed.err
    for run in (stopped, completed):
        assert not run.diverged()
        assert run.device["device"]["stalls"] == 1
        assert run.device["device"]["late"] >= 25  # the stalled periods, sent late
        assert "device-sim: fell behind by 3" in run.device_err  # 30 ms and the catching up
        assert "at t = 0.5" in run.device_err
