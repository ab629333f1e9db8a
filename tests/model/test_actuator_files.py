"""Actuators in arm files: ``[segments.actuator]`` tables, strictly validated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softmpc.errors import ConfigError
from softmpc.io.arm_file import arm_from_mapping, load_arm
from softmpc.model.actuators import IdealTorque, PressureLag, ValveChamber
from softmpc.model.arm import PAPER_ARM
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant

MODELS = Path(__file__).resolve().parents[2] / "models"
SEGMENT = {"length": 0.067, "mass": 0.02, "stiffness": 0.068, "damping": 0.0029}


def _arm(*actuators: dict[str, object]) -> dict[str, object]:
    return {"segments": [{**SEGMENT, "actuator": a} for a in actuators]}


def test_the_pneumatic_finger_has_a_pressure_lag_per_segment() -> None:
    arm = load_arm(MODELS / "pneumatic_finger.toml")
    assert arm.segments == PAPER_ARM.segments
    assert arm.actuator == PressureLag(
        gain=1e-6, p_min=0.0, p_max=150e3, tau_up=0.03, tau_down=0.05
    ).for_segments(2)
    plant = Plant(CurvatureDynamics(arm))
    assert isinstance(plant.actuator, PressureLag)
    assert (plant.n_z, plant.n_u) == (2, 2)


def test_the_valve_finger_has_a_valve_per_segment_and_runs() -> None:
    arm = load_arm(MODELS / "valve_finger.toml")
    assert arm.segments == PAPER_ARM.segments
    assert arm.actuator == ValveChamber(
        gain=1e-6, conductance=1e-9, critical_ratio=0.4, supply_pressure=250e3, volume=8e-6
    ).for_segments(2)
    from softmpc.studies.run import run_scenario

    res = run_scenario("ramp", "actuator-mpc", t_final=0.3, arm=arm)
    assert res.u is not None
    assert res.z is not None
    assert np.abs(res.u).max() <= 1.0  # valve openings
    assert res.z.max() > 5e3  # the loop filled the chambers
    assert np.all(res.q[-1] > 0.05)  # towards the ramp's 0.1 rad hold


def test_an_arm_without_actuator_tables_keeps_the_ideal_torque() -> None:
    arm = load_arm(MODELS / "paper_arm.toml")
    assert arm.actuator is None
    assert isinstance(Plant(CurvatureDynamics(arm)).actuator, IdealTorque)


def test_per_segment_values_are_combined() -> None:
    arm = arm_from_mapping(
        _arm(
            {"type": "valve_chamber", "volume": 8e-6, "supply_pressure": 250e3},
            {"type": "valve_chamber", "volume": 5e-6},
        )
    )
    assert isinstance(arm.actuator, ValveChamber)
    np.testing.assert_allclose(arm.actuator.volume, [8e-6, 5e-6], rtol=0.0)
    np.testing.assert_allclose(arm.actuator.supply_pressure, [250e3, 250e3], rtol=0.0)


def test_scaling_an_arm_keeps_its_actuator() -> None:
    arm = load_arm(MODELS / "pneumatic_finger.toml")
    assert arm.scaled(mass=1.2).actuator == arm.actuator


@pytest.mark.parametrize(
    ("actuators", "match"),
    [
        (
            [{"type": "pressure_lag", "tau_upp": 0.02}, {"type": "pressure_lag"}],
            r"unknown key 'segments\[0\]\.actuator\.tau_upp'; did you mean 'tau_up'\?",
        ),
        (
            [{"type": "pressure_lag", "p_max": "150 kPa"}, {"type": "pressure_lag"}],
            r"segments\[0\]\.actuator\.p_max must be a number in SI units \[Pa\], got the string",
        ),
        (
            [{"type": "pressure_lag"}, {"type": "pressure_lag", "tau_down": -0.05}],
            r"segments\[1\]\.actuator: tau_down must be >= 0 \[s\], got -0.05",
        ),
        (
            [{"type": "pressure_lag"}, {"type": "pressure_lag", "p_min": 2e5}],
            r"segments\[1\]\.actuator: p_min must be < p_max",
        ),
        (
            [{"type": "valve_chamber", "supply_pressure": -1e4}, {"type": "valve_chamber"}],
            r"segments\[0\]\.actuator: supply_pressure must be > 0",
        ),
        (
            [{"type": "pressure_lagg"}, {"type": "pressure_lag"}],
            r"segments\[0\]\.actuator\.type must be one of .*; did you mean 'pressure_lag'\?",
        ),
        (
            [{"type": "pressure_lag"}, {"type": "valve_chamber"}],
            r"segments\[1\]\.actuator\.type must be the same for every segment",
        ),
        (
            [{"type": "pressure_lag", "antagonistic": 1}, {"type": "pressure_lag"}],
            r"segments\[0\]\.actuator\.antagonistic must be true or false, got 1",
        ),
    ],
)
def test_bad_actuator_tables_are_refused(actuators: list[dict[str, object]], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        arm_from_mapping(_arm(*actuators))


def test_every_segment_or_none_has_an_actuator() -> None:
    mapping = {"segments": [{**SEGMENT, "actuator": {"type": "pressure_lag"}}, SEGMENT]}
    with pytest.raises(ConfigError, match=r"segments\[1\]\.actuator must be a table"):
        arm_from_mapping(mapping)


def test_softmpc_run_drives_the_pneumatic_finger_through_the_inverse_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """softmpc run --arm models/pneumatic_finger.toml: the MPC's torques become pressure
    commands (InverseActuator); the run records the commands u and the pressures z."""
    from softmpc.cli import main
    from softmpc.sim.result import SimulationResult

    finger = Path(__file__).resolve().parents[2] / "models" / "pneumatic_finger.toml"
    out = tmp_path / "run"
    argv = ["--arm", str(finger), "run", "--scenario", "ramp", "--controller", "mpc"]
    assert main([*argv, "--t-final", "0.05", "--out", str(out)]) == 0
    capsys.readouterr()
    result = SimulationResult.load_npz(next(out.glob("*.npz")))
    assert result.u is not None
    assert result.z is not None
    assert result.z.shape == (51, 2)
    assert np.all(result.u >= 0.0)  # within [p_min, p_max]
    assert np.all(result.u <= 150e3)
    assert result.z[-1].max() > 1e3  # the chambers filled


def test_the_reproduction_refuses_an_actuated_arm(capsys: pytest.CaptureFixture[str]) -> None:
    """softmpc reproduce's paper study is a torque study: one line, exit 2, for an actuated
    arm, before any run (tests/cli/test_cli.py: whichever way --arm is given and whichever
    studies run)."""
    from softmpc.cli import main

    finger = Path(__file__).resolve().parents[2] / "models" / "pneumatic_finger.toml"
    assert main(["--arm", str(finger), "reproduce", "--t-final", "0.01", "--no-replay"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(
        "softmpc: error: softmpc reproduce's paper study runs torque controllers [N·m] on the "
        "arm, but this arm's segments carry a PressureLag actuator, whose commands are not "
        "torques"
    ), err[0]
