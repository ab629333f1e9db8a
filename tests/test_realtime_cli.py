"""``softmpc control`` and ``softmpc device-sim`` through main(): refusals, exit codes, log.

The device is a SimulatedDevice thread on 127.0.0.1 that each test stops.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc.cli.app import main
from softmpc.cli.control import WATCHDOG_EXIT
from softmpc.ident.data import load_records
from softmpc.model.plant import Plant
from softmpc.realtime import SimulatedDevice


def test_control_refuses_a_non_loopback_device(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["control", "--device", "udp://192.0.2.1:9000", "--t-final", "0.1"]) == 2
    assert "loopback" in capsys.readouterr().err


def test_device_sim_refuses_a_non_loopback_host(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["device-sim", "--port", "0", "--host", "192.0.2.1", "--duration", "0.1"]) == 2
    assert "--allow-remote" in capsys.readouterr().err


def test_control_with_no_device_listening_is_one_line_exit_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # a port in the dynamic range nobody serves: the connection times out (1 s)
    assert main(["control", "--device", "udp://127.0.0.1:9", "--t-final", "0.1"]) == 2
    assert "no measurement from the device" in capsys.readouterr().err


@pytest.mark.wall_clock
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_control_runs_and_writes_a_log_fit_reads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plant = Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))
    log = tmp_path / "run.csv"
    with SimulatedDevice(plant, rate=500.0, measure_dq=True, q0=[0.1, 0.1]) as device:
        code = main(["control", "--device", f"udp://127.0.0.1:{device.port}", "--rate", "500",
                     "--t-final", "0.6", "--log", str(log)])  # fmt: skip
    assert code == 0
    assert '"periods": 300' in capsys.readouterr().out
    records = load_records(log, softmpc.PAPER_ARM)
    np.testing.assert_allclose(records[0].t[-1], 0.598, atol=1e-12)
    assert records[0].dq is not None  # the device measured q̇: the log carries it
    assert log.read_text(encoding="utf-8").startswith("# device:")


@pytest.mark.wall_clock
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_control_exits_3_when_the_watchdog_stops_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plant = Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM))
    with SimulatedDevice(
        plant, rate=500.0, measure_dq=True, q0=[0.1, 0.1], blackout=(0.1, 1.0)
    ) as device:
        code = main(["control", "--device", f"udp://127.0.0.1:{device.port}", "--rate", "500",
                     "--t-final", "0.6", "--watchdog", "5"])  # fmt: skip
    assert code == WATCHDOG_EXIT
    assert "watchdog: no valid measurement for 5 periods" in capsys.readouterr().err
