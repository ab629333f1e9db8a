"""arm_to_toml / save_arm: what they write, load_arm reads back exactly."""

from __future__ import annotations

import pytest

import softmpc
from softmpc.errors import OutputExistsError
from softmpc.io.arm_file import arm_to_toml, load_arm, save_arm


@pytest.mark.parametrize(
    "actuator",
    [
        None,
        softmpc.PressureLag(
            gain=(1.1e-6, 0.9e-6), tau_up=(0.031, 0.029), tau_down=0.05, delay=0.004
        ),
        softmpc.PressureLag(gain=2e-6, antagonistic=True, p_min=(0.0, 1e3)),
        softmpc.ValveChamber(conductance=(1e-9, 2e-9), volume=9e-6),
    ],
)
def test_round_trip(tmp_path, rng, actuator) -> None:
    segments = tuple(
        softmpc.Segment(
            length=rng.uniform(0.05, 0.1),
            mass=rng.uniform(0.01, 0.03),
            stiffness=rng.uniform(0.05, 0.1),
            damping=rng.uniform(1e-3, 4e-3),
            inertia=rng.uniform(0.0, 1e-6),
            radius=0.01,
        )
        for _ in range(2)
    )
    arm = softmpc.SoftArm(segments=segments, gravity=(0.1, -9.7, 0.0), actuator=actuator)
    path = save_arm(arm, tmp_path / "arm.toml", header="a test arm\nsecond line")
    assert load_arm(path) == arm
    assert path.read_text().startswith("# a test arm\n# second line\n")


def test_refuses_to_overwrite_without_force(tmp_path) -> None:
    path = save_arm(softmpc.PAPER_ARM, tmp_path / "arm.toml")
    with pytest.raises(OutputExistsError, match="exists already"):
        save_arm(softmpc.PAPER_ARM, path, force=False)
    assert "stiffness = 0.068" in arm_to_toml(softmpc.PAPER_ARM)
