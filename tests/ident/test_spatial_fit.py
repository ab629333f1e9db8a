"""``softmpc.fit`` and ``softmpc excite`` on a spatial arm: the spatial parameters, the data
columns per coordinate, the Jacobian's fallback to forward differences.

The truth is a known arm: its record is simulated, the fit starts from perturbed values
and must come back to the arm's own numbers.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc.cli.app import main
from softmpc.errors import DataError, InvalidParameterError
from softmpc.ident.data import as_records, coordinate_columns, load_records
from softmpc.ident.excite import excite
from softmpc.ident.parameters import parametrise
from softmpc.ident.problem import Problem
from softmpc.io.arm_file import arm_to_toml
from softmpc.model.layout import ELONGATION_SCALE

FITTED = ("stiffness", "stiffness_y", "damping", "axial_stiffness", "axial_damping", "mass")
PERTURBATION = {
    "stiffness": 1.3,
    "stiffness_y": 0.8,
    "damping": 0.7,
    "axial_stiffness": 0.8,
    "axial_damping": 1.25,
    "mass": 1.2,
}


def _segment() -> softmpc.Segment:
    """The spatial trunk's base segment (models/spatial_trunk.toml), stiffer on by (its
    stiffness_y 0.15 N·m/rad against 0.119 on bx)."""
    return softmpc.Segment(
        length=0.1, mass=0.0389, stiffness=0.119, damping=0.0048, inertia=3.46e-5,
        radius=0.015, spatial=True, elongation=True, stiffness_y=0.15,
        axial_stiffness=17.7, axial_damping=0.177, axial_inertia=4.4e-6,
    )  # fmt: skip


TRUTH = softmpc.SoftArm(segments=(_segment(),), gravity=(0.0, 0.0, 9.81))
GUESS = softmpc.SoftArm(
    segments=(
        dataclasses.replace(
            TRUTH.segments[0],
            **{k: getattr(TRUTH.segments[0], k) * f for k, f in PERTURBATION.items()},
        ),
    ),
    gravity=TRUTH.gravity,
)


@pytest.fixture(scope="module")
def clean() -> softmpc.SimulationResult:
    return excite(TRUTH, "steps", 1.0, noise=0.0, seed=1)


def test_excitation_moves_every_coordinate_the_elongation_at_a_tenth(clean) -> None:
    assert clean.q.shape == (1001, 3)
    assert clean.tau.shape == (1001, 3)
    span = np.ptp(clean.q_ref, axis=0)
    assert np.all(span > 0.0)
    np.testing.assert_allclose(span[2] / span[:2].max(), ELONGATION_SCALE, rtol=1.0)
    assert span[2] < 0.2 * span[:2].max()


@pytest.mark.timeout(400)
def test_fit_recovers_the_spatial_parameters_noise_free(clean) -> None:
    result = softmpc.fit(clean, GUESS, FITTED, initial_state="rest", validation=0.0)
    seg = TRUTH.segments[0]
    for name in FITTED:
        # measured: within 3e-9 of the truth (the least squares' own tolerance)
        np.testing.assert_allclose(result.values[f"{name}1"], getattr(seg, name), rtol=1e-6)
    fitted = result.arm.segments[0]
    assert fitted.stiffness_y == pytest.approx(0.15, rel=1e-6)
    assert fitted.axial_inertia == seg.axial_inertia  # not fitted: the initial arm's


@pytest.mark.timeout(400)
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_fit_with_noise_recovers_the_spatial_parameters_within_their_uncertainty() -> None:
    noisy = excite(TRUTH, "steps", 1.0, noise=1e-3, seed=1)
    result = softmpc.fit(noisy, GUESS, FITTED, initial_state="rest", validation=0.0)
    seg = TRUTH.segments[0]
    # measured with σ = 1e-3 rad over 1 s: the stiffnesses and the bending damping within
    # 0.06 %, the mass within 1.2 %, the axial damping (barely excited) within 1.3 % and
    # every one within 1.4 standard errors
    tolerance = {"mass": 0.03, "axial_damping": 0.1}
    for name in FITTED:
        value, truth = result.values[f"{name}1"], getattr(seg, name)
        np.testing.assert_allclose(value, truth, rtol=tolerance.get(name, 0.005))
        assert abs(value - truth) <= 3.0 * result.stderr[f"{name}1"]


def test_spatial_sensitivity_falls_back_to_differences(clean) -> None:
    param = parametrise(GUESS, ("stiffness",))
    problem = Problem(param, as_records(clean, TRUTH), jacobian="sensitivity")
    assert not problem.sensitive


def test_spatial_parameters_labels_and_refusals() -> None:
    iso = dataclasses.replace(TRUTH.segments[0], stiffness_y=None)
    no_e = dataclasses.replace(
        iso, elongation=False, axial_stiffness=0.0, axial_damping=0.0, axial_inertia=0.0
    )
    arm = softmpc.SoftArm(segments=(iso, no_e), gravity=TRUTH.gravity)
    p = parametrise(arm, ("stiffness_y", "axial_stiffness", "offset"))
    assert p.labels == ["stiffness_y1", "stiffness_y2", "axial_stiffness1",
                        "offset1", "offset2", "offset3", "offset4", "offset5"]  # fmt: skip
    theta = p.theta0()
    np.testing.assert_allclose(np.exp(theta[:3]), [0.119, 0.119, 17.7])  # by starts at bx's
    built, offset, _ = p.build(theta + np.r_[np.log(2.0), 0.0, 0.0, np.zeros(5)])
    assert built.segments[0].stiffness_y == pytest.approx(0.238)
    assert built.segments[1].stiffness_y == pytest.approx(0.119)
    assert built.segments[0].stiffness == 0.119
    assert offset.shape == (5,)
    with pytest.raises(InvalidParameterError, match=r"'axial_stiffness' belongs to a spatial"):
        parametrise(softmpc.PAPER_ARM, ("axial_stiffness",))
    flat = softmpc.SoftArm(segments=(no_e,), gravity=TRUTH.gravity)
    with pytest.raises(InvalidParameterError, match=r"no segment of the arm has elongation"):
        parametrise(flat, ("axial_damping",))
    with pytest.raises(InvalidParameterError, match=r"'relaxation'.*the arm is spatial"):
        parametrise(flat, ("relaxation",))


def test_csv_columns_per_coordinate_round_trip(clean, tmp_path: Path) -> None:
    assert coordinate_columns(TRUTH, "q") == ["q_bx1", "q_by1", "q_e1"]
    path = clean.save_csv(tmp_path / "spatial.csv")
    (record,) = load_records(path, TRUTH)
    np.testing.assert_allclose(record.q, clean.q, rtol=0, atol=0)
    np.testing.assert_allclose(record.u, clean.tau[: record.u.shape[0]], rtol=0, atol=0)
    (npz,) = load_records(clean.save_npz(tmp_path / "spatial.npz"), TRUTH)
    np.testing.assert_allclose(npz.q, clean.q, rtol=0, atol=0)
    # a planar record given to the spatial arm: its columns are named
    with pytest.raises(DataError, match=r"missing column\(s\) q_bx1, q_by1, q_e1, tau_bx1"):
        load_records(_csv(tmp_path, ["q1", "tau1"]), TRUTH)
    # a two-segment spatial record given to the one-segment arm
    two = [f"{p}_{c}{i}" for p in ("q", "tau") for i in (1, 2) for c in ("bx", "by", "e")]
    with pytest.raises(DataError, match=r"column q_bx2 found, but the arm has 1 spatial"):
        load_records(_csv(tmp_path, two), TRUTH)
    # the spatial record given to a planar arm
    with pytest.raises(DataError, match=r"missing column\(s\) q1, tau1"):
        load_records(path, softmpc.SoftArm(segments=(softmpc.PAPER_ARM.segments[0],)))


def _csv(tmp_path: Path, columns: list[str]) -> Path:
    """A CSV of five zero samples with columns t and ``columns``."""
    path = tmp_path / "other.csv"
    rows = "".join(f"{k * 1e-3}" + ",0" * len(columns) + "\n" for k in range(5))
    path.write_text(",".join(["t", *columns]) + "\n" + rows, encoding="utf-8")
    return path


@pytest.mark.timeout(400)
@pytest.mark.filterwarnings("ignore::softmpc.errors.SoftMPCWarning")
def test_cli_excite_and_fit_a_spatial_arm(tmp_path: Path) -> None:
    truth = tmp_path / "truth.toml"
    truth.write_text(arm_to_toml(TRUTH), encoding="utf-8")
    guess = tmp_path / "guess.toml"
    guess.write_text(arm_to_toml(GUESS), encoding="utf-8")
    data = tmp_path / "data.csv"
    assert main(["excite", "--arm", str(truth), "--t-final", "1", "--noise", "0",
                 "--seed", "1", "--out", str(data)]) == 0  # fmt: skip
    header = data.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header[:4] == ["t", "q_bx1", "q_by1", "q_e1"]
    assert {"tau_bx1", "tau_by1", "tau_e1", "tip_z"} <= set(header)
    out = tmp_path / "fit"
    code = main(["fit", str(data), "--arm", str(guess), "--fit", "stiffness,axial_stiffness",
                 "--initial-state", "rest", "--holdout", "0", "--out", str(out)])  # fmt: skip
    assert code == 0
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "- training: q_bx1 " in report  # the NRMSE per coordinate, named
    assert ", q_e1 " in report
    fitted = softmpc.load_arm(out / "fitted_arm.toml").segments[0]
    # the other perturbed parameters stay wrong, so the two fitted ones absorb them: the
    # fit only needs to move them towards the truth from 1.3x and 0.8x
    assert abs(fitted.stiffness / 0.119 - 1.0) < 0.3
    assert abs(fitted.axial_stiffness / 17.7 - 1.0) < 0.2


@pytest.mark.timeout(400)
def test_fit_recovers_the_chamber_gain_of_a_spatial_arm(tmp_path: Path) -> None:
    """Three chambers at 0°, 120°, 240° around the segment (the trunk's base segment's):
    the record of its pressures, through the CSV (u1..u3), gives back the gain and the
    filling time constant from 1.3x and 0.7x."""
    chambers = softmpc.PressureLag(
        gain=8.84e-7, p_max=150e3, tau_up=0.03, tau_down=0.05,
        chamber_angles=(0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0), chamber_radius=0.0075,
    )  # fmt: skip
    truth = dataclasses.replace(TRUTH, actuator=chambers)
    record = excite(truth, "steps", 1.0, noise=0.0, seed=1)
    assert record.u.shape == (1001, 3)
    assert np.ptp(record.u, axis=0).max() > 1e4  # [Pa]: the chambers are driven
    path = record.save_csv(tmp_path / "chambers.csv")
    guess = dataclasses.replace(
        truth, actuator=dataclasses.replace(chambers, gain=1.3 * 8.84e-7, tau_up=0.7 * 0.03)
    )
    names = ("gain", "tau_up")
    result = softmpc.fit(path, guess, names, initial_state="rest", validation=0.0)
    for name, truth_value in zip(names, (8.84e-7, 0.03), strict=True):
        np.testing.assert_allclose(result.values[f"{name}1"], truth_value, rtol=1e-6)
    assert result.arm.actuator.chamber_angles == chambers.chamber_angles
