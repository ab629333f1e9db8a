"""``fit(..., parameters=[..., "relaxation"])``: a viscoelastic arm's branches identified
from ``softmpc excite`` data, with intervals, and the elastic fit beside it (the BIC
chooses the viscoelastic arm on data that have branches and the elastic one on data that
have none)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from softmpc.errors import InvalidParameterError
from softmpc.ident import fit
from softmpc.ident.excite import excite
from softmpc.ident.parameters import RELAXATION_GUESS, parametrise
from softmpc.ident.report import report_markdown
from softmpc.model.arm import PAPER_ARM, Segment, SoftArm

pytestmark = pytest.mark.timeout(600)

TRUE_BRANCHES = (((0.045, 0.25),), ((0.025, 0.6),))
"""Each segment's SLS branch (stiffness [N·m/rad], time constant [s]) of the data's arm."""


def with_branches(arm: SoftArm, branches: tuple[tuple[tuple[float, float], ...], ...]) -> SoftArm:
    """``arm`` with ``branches`` per segment."""
    return SoftArm(
        segments=tuple(
            Segment(s.length, s.mass, s.stiffness, s.damping, viscoelastic=b)
            for s, b in zip(arm.segments, branches, strict=True)
        ),
        gravity=arm.gravity,
    )


def quiet_fit(*args: object, **kwargs: object) -> object:
    """``fit`` with its identifiability and consistency warnings silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit(*args, **kwargs)  # type: ignore[arg-type]


def test_relaxation_expands_into_two_entries_per_branch() -> None:
    par = parametrise(PAPER_ARM, ["relaxation"])
    assert par.labels == [
        "relaxation_stiffness1",
        "relaxation_time1",
        "relaxation_stiffness2",
        "relaxation_time2",
    ]
    k, tau = RELAXATION_GUESS
    arm, _, _ = par.build(par.theta0())
    assert arm.segments[1].viscoelastic == ((k * PAPER_ARM.segments[1].stiffness, tau),)
    prony = with_branches(PAPER_ARM, (((0.03, 0.1), (0.01, 2.0)), ()))
    assert parametrise(prony, ["relaxation"]).labels == [
        "relaxation_stiffness1_1",
        "relaxation_time1_1",
        "relaxation_stiffness1_2",
        "relaxation_time1_2",
    ]
    shared = parametrise(prony, ["relaxation:shared"], bounds={"relaxation_time": (0.5, 2.0)})
    assert shared.labels == ["relaxation_stiffness:shared", "relaxation_time:shared"]
    assert (shared.parameters[1].lower, shared.parameters[1].upper) == (0.5, 2.0)
    built, _, _ = shared.build(np.log([2.0, 1.5]))
    np.testing.assert_allclose(built.segments[0].viscoelastic, [(0.06, 0.15), (0.02, 3.0)])
    assert built.segments[1].viscoelastic == ()
    with pytest.raises(InvalidParameterError, match="bounds: unknown parameter 'relaxation_tme'"):
        parametrise(PAPER_ARM, ["relaxation"], bounds={"relaxation_tme": (0.1, 1.0)})


def test_fit_recovers_the_branches_and_prefers_the_viscoelastic_arm() -> None:
    truth = with_branches(PAPER_ARM, TRUE_BRANCHES)
    data = excite(truth, "steps", 2.0, noise=1e-4, seed=2)
    result = quiet_fit(data, PAPER_ARM, ["stiffness", "relaxation"], validation=0.2)
    expected = {
        "relaxation_stiffness1": 0.045,
        "relaxation_time1": 0.25,
        "relaxation_stiffness2": 0.025,
        "relaxation_time2": 0.6,
    }
    for label, value in expected.items():
        assert result.values[label] == pytest.approx(value, rel=0.10), label  # type: ignore[attr-defined]
        low, high = result.intervals[label]  # type: ignore[attr-defined]
        assert low < result.values[label] < high  # type: ignore[attr-defined]
    assert result.arm.is_viscoelastic  # type: ignore[attr-defined]
    comparison = result.comparison  # type: ignore[attr-defined]
    assert comparison is not None
    assert comparison.preferred == "viscoelastic"
    assert comparison.rms["elastic"] > 2 * comparison.rms["viscoelastic"]
    assert set(comparison.elastic_values) == {"stiffness1", "stiffness2"}
    text = report_markdown(result, ["steps"])  # type: ignore[arg-type]
    assert "## Viscoelastic or elastic" in text
    assert "The BIC prefers the **viscoelastic** arm" in text
    assert result.to_dict()["comparison"]["preferred"] == "viscoelastic"  # type: ignore[attr-defined]


def test_fit_prefers_the_elastic_arm_on_data_without_branches() -> None:
    data = excite(PAPER_ARM, "steps", 4.0, noise=1e-4, seed=3)
    result = quiet_fit(data, PAPER_ARM, ["stiffness", "relaxation"], validation=0.2)
    comparison = result.comparison  # type: ignore[attr-defined]
    assert comparison is not None
    assert comparison.preferred == "elastic"
    assert comparison.unknowns["viscoelastic"] == comparison.unknowns["elastic"] + 4
    np.testing.assert_allclose(
        [comparison.elastic_values["stiffness1"], comparison.elastic_values["stiffness2"]],
        PAPER_ARM.stiffness,
        rtol=0.01,
    )
