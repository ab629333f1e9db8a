"""A peer for the contact law: the free-object cases of test_free_body.py in MuJoCo
(soft-constraint contacts, an implementation that shares nothing with softmpc), agreeing
on sliding against sticking, the sliding and rolling accelerations and the rest pose.

The cases are scripts/tools/contact_study.py's (which prints them for docs/contact.md).
The two models differ by design (docs/contact.md): MuJoCo's contacts are soft constraints
(solref time constant 0.02 s, its default), softmpc's a Hunt–Crossley penalty; MuJoCo's
friction cone is exact where softmpc's is regularised by v_s. So the rest pose agrees to
the two penetrations (< 0.3 mm), accelerations to 1 %, and sticking means both moved less
than a millimetre.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the peer needs MuJoCo: pip install mujoco")

ROOT = Path(__file__).resolve().parents[3]
G = 9.81
T_FINAL = 0.4


def _load_study() -> ModuleType:
    path = ROOT / "scripts" / "tools" / "contact_study.py"
    spec = importlib.util.spec_from_file_location("contact_study", path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


STUDY = _load_study()


@pytest.mark.parametrize("ratio", [0.7, 1.3])
def test_sliding_and_sticking_agree_with_mujoco(ratio: float) -> None:
    mu = 0.5
    alpha = float(np.arctan(ratio * mu))
    t, centre, _ = STUDY.softmpc_run(alpha, mu, "box", T_FINAL)
    ours = STUDY.downhill(alpha, centre)
    tm, centre = STUDY.mujoco_run(alpha, mu, "box", T_FINAL)
    theirs = STUDY.downhill(alpha, centre)
    if ratio < 1.0:
        assert abs(ours[-1]) < 1e-3
        assert abs(theirs[-1]) < 1e-3
    else:
        expected = G * (np.sin(alpha) - mu * np.cos(alpha))
        np.testing.assert_allclose(STUDY.acceleration(t, ours), expected, rtol=0.01)
        np.testing.assert_allclose(STUDY.acceleration(tm, theirs), expected, rtol=0.01)
        np.testing.assert_allclose(ours[-1], theirs[-1], rtol=0.02)


def test_a_rolling_ball_agrees_with_mujoco() -> None:
    """A ball on a rough incline rolls at (5/7) g sin α in both."""
    alpha, mu = np.radians(20.0), 1.0
    t, ours, _ = STUDY.softmpc_run(alpha, mu, "ball", T_FINAL)
    tm, theirs = STUDY.mujoco_run(alpha, mu, "ball", T_FINAL)
    expected = 5.0 / 7.0 * G * np.sin(alpha)
    ours_a = STUDY.acceleration(t, STUDY.downhill(alpha, ours))
    theirs_a = STUDY.acceleration(tm, STUDY.downhill(alpha, theirs))
    np.testing.assert_allclose(ours_a, expected, rtol=0.01)
    np.testing.assert_allclose(theirs_a, expected, rtol=0.01)


def test_the_rest_pose_agrees_with_mujoco() -> None:
    """A box set down on a flat floor: both settle on it, level, within their penetrations."""
    half = STUDY.HALF[2]
    _, ours, _ = STUDY.softmpc_run(0.0, 0.5, "box", T_FINAL)
    _, theirs = STUDY.mujoco_run(0.0, 0.5, "box", T_FINAL)
    np.testing.assert_allclose(ours[-1], [0.0, 0.0, half], atol=2e-4)
    np.testing.assert_allclose(theirs[-1], [0.0, 0.0, half], atol=3e-4)
    np.testing.assert_allclose(ours[-1], theirs[-1], atol=3e-4)
    assert abs(ours[-1, 2] - ours[-50, 2]) < 1e-6  # at rest


def test_an_impact_dissipates_in_both() -> None:
    """A ball dropped 3 cm: both lose energy at the impact; MuJoCo's default contact is
    critically damped (no rebound), softmpc's rebounds less than a tenth of the drop."""
    t, ours, energy = STUDY.softmpc_run(0.0, 0.5, "ball", T_FINAL, height=0.03)
    tm, theirs = STUDY.mujoco_run(0.0, 0.5, "ball", T_FINAL, height=0.03)
    radius = STUDY.RADIUS
    assert STUDY.rebound(t, ours[:, 2] - radius) < 3e-3
    assert STUDY.rebound(tm, theirs[:, 2] - radius) < 3e-3
    assert energy[-1] < 0.5 * energy[0]
    np.testing.assert_allclose(ours[-1, 2], theirs[-1, 2], atol=3e-4)
