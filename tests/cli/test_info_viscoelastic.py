"""``softmpc info`` on an arm with viscoelastic segments lists each segment's branches."""

from __future__ import annotations

from pathlib import Path

import pytest

from softmpc.cli import main

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_info_lists_the_branches(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", "--arm", str(MODELS / "viscoelastic_arm.toml")]) == 0
    out = capsys.readouterr().out
    assert "segment 1 viscoelastic branches: k = 0.04 N·m/rad, τ = 0.3 s" in out
    assert "segment 2 viscoelastic branches: k = 0.03 N·m/rad, τ = 0.5 s" in out
    assert main(["info", "--arm", str(MODELS / "paper_arm.toml")]) == 0
    assert "viscoelastic" not in capsys.readouterr().out
