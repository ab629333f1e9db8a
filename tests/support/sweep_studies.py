"""Small study files and helpers shared by the sweep tests (tests/studies/test_sweep_*.py).

Every closed-loop run of these studies is tiny (t_final 0.05 s at physics_dt 2e-4 s, a
fraction of a second each), so the sweep tests run in seconds.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from softmpc.studies import sweep

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

TINY = """
[study]
name = "tiny"
scenario = "ramp"
controllers = ["mpc", "pid"]
t_final = 0.05
physics_dt = 2e-4
seed = 3

[grid]
"plant.mass_scale" = [0.8, 1.2]
"plant.stiffness_scale" = {start = 0.9, stop = 1.1, num = 2}
"""
"""A 2 x 2 grid, the paper's two controllers, simulate's default integrator."""

MC = """
[study]
name = "mc"
controllers = ["pid"]
t_final = 0.05
physics_dt = 2e-4
seed = 11

[monte_carlo]
samples = 3

[monte_carlo.parameters]
"plant.mass_scale" = {distribution = "uniform", low = 0.7, high = 1.3}
"plant.damping_scale" = {distribution = "truncnormal", mean = 1.0, std = 0.2, low = 0.5, high = 1.5}
"""
"""Three Monte Carlo samples of two plant scales, the PID."""


def study(text: str = TINY) -> sweep.Study:
    """The study of a study file's text."""
    return sweep.study_from_mapping(tomllib.loads(text))


def write_study(folder: Path, text: str, name: str = "study.toml") -> Path:
    """Write a study file into ``folder``; return its path."""
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def journal_rows(out: Path) -> list[dict[str, Any]]:
    """The rows of the journal in ``out`` (without its header), in completion order."""
    lines = (out / sweep.JOURNAL_NAME).read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines[1:]]
