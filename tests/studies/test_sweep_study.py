"""Studies, study files, parameters and controllers of a sweep (softmpc.studies.sweep.study,
.study_file, .parameters, .controllers, .distributions): no Dask cluster here."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sweep_studies import MC, TINY, study, write_study

from softmpc.cli import main
from softmpc.controllers import CONTROLLERS
from softmpc.errors import ConfigError
from softmpc.io.arm_file import load_arm
from softmpc.studies import sweep

pytestmark = pytest.mark.usefixtures("no_leftover_processes")

ROOT = Path(__file__).resolve().parents[2]

# ---- points, determinism ----------------------------------------------------------------


def test_grid_points_are_the_cartesian_product_with_controllers_innermost():
    s = study()
    points = s.points()
    assert s.n_points == 2 * 2 * 2
    assert [p.index for p in points] == list(range(8))
    assert [p.controller for p in points] == ["mpc", "pid"] * 4
    cells = [dict(p.values) for p in points[::2]]
    assert cells == [
        {"plant.mass_scale": m, "plant.stiffness_scale": k} for m in (0.8, 1.2) for k in (0.9, 1.1)
    ]
    assert all(p.sample is None for p in points)


def test_monte_carlo_draws_depend_only_on_seed_sample_and_name():
    first = [p.values for p in study(MC).points()]
    assert first == [p.values for p in study(MC).points()]
    # Another seed gives other plants; the same seed in a different file order gives the same.
    other_seed = study(MC.replace("seed = 11", "seed = 12"))
    assert [p.values for p in other_seed.points()] != first
    swapped = (
        MC.replace('"plant.mass_scale" = {distribution = "uniform", low = 0.7, high = 1.3}\n', "")
        + '"plant.mass_scale" = {distribution = "uniform", low = 0.7, high = 1.3}\n'
    )
    by_name = [dict(p.values) for p in study(swapped).points()]
    assert by_name == [dict(v) for v in first]
    # Dropping one parameter leaves the other's draws unchanged.
    mass_only = MC.split('"plant.damping_scale"')[0]
    assert [dict(p.values)["plant.mass_scale"] for p in study(mass_only).points()] == [
        dict(v)["plant.mass_scale"] for v in first
    ]


def test_monte_carlo_distributions_have_the_stated_moments():
    n = 4000
    cases = {
        "uniform": ({"low": 0.7, "high": 1.3}, 1.0, 0.6 / np.sqrt(12.0)),
        "normal": ({"mean": 2.0, "std": 0.5}, 2.0, 0.5),
        "lognormal": ({"mean": 0.0, "sigma": 0.1}, np.exp(0.005), None),
    }
    for kind, (params, mean, std) in cases.items():
        s = sweep.Study(
            controllers=("pid",),
            samples=n,
            distributions=(("pid.kp", sweep.Distribution(kind, params)),),
        )
        draws = np.array([s.draws(k)["pid.kp"] for k in range(n)])
        np.testing.assert_allclose(draws.mean(), mean, atol=4 * draws.std() / np.sqrt(n))
        if std is not None:
            np.testing.assert_allclose(draws.std(), std, rtol=0.05)
        if kind == "uniform":
            assert draws.min() >= 0.7
            assert draws.max() <= 1.3
    trunc = sweep.Distribution("truncnormal", {"mean": 1.0, "std": 1.0, "low": 0.9, "high": 1.1})
    rng = np.random.default_rng(0)
    values = np.array([trunc.draw(rng) for _ in range(500)])
    assert values.min() >= 0.9
    assert values.max() <= 1.1


# ---- bad study files --------------------------------------------------------------------

DP5 = TINY.replace("seed = 3", 'seed = 3\nintegrator = "dp5"')

BAD_STUDIES = {
    "unknown parameter": (
        TINY.replace('"plant.mass_scale"', '"plant.mas_scale"'),
        r"grid: unknown parameter 'plant.mas_scale'; did you mean 'plant.mass_scale'",
    ),
    "empty axis": (
        TINY.replace('"plant.mass_scale" = [0.8, 1.2]', '"plant.mass_scale" = []'),
        r"grid.plant.mass_scale is empty",
    ),
    "unknown distribution": (
        MC.replace('distribution = "uniform"', 'distribution = "unifrom"'),
        r"monte_carlo.parameters.plant.mass_scale.distribution: unknown distribution "
        r"'unifrom'; did you mean 'uniform'",
    ),
    "low >= high": (
        MC.replace("low = 0.7, high = 1.3", "low = 1.3, high = 0.7"),
        r"monte_carlo.parameters.plant.mass_scale: uniform needs low < high, got low=1.3",
    ),
    "negative std": (
        MC.replace("std = 0.2", "std = -0.2"),
        r"monte_carlo.parameters.plant.damping_scale: truncnormal spread must be >= 0",
    ),
    "missing distribution parameter": (
        MC.replace(", high = 1.3}", "}"),
        r"uniform takes parameters low, high, got low",
    ),
    "unknown key": (
        TINY.replace("t_final = 0.05", "t_finel = 0.05"),
        r"unknown key 'study.t_finel'; did you mean 't_final'",
    ),
    "bad grid value": (
        TINY.replace("[0.8, 1.2]", "[0.8, -1.2]"),
        r"grid.plant.mass_scale must be > 0, got -1.2",
    ),
    "parameter of an absent controller": (
        TINY.replace('controllers = ["mpc", "pid"]', 'controllers = ["pid"]').replace(
            '"plant.mass_scale"', '"mpc.psi_tau"'
        ),
        r"grid: parameter mpc.psi_tau applies to controller 'mpc', but the study runs \['pid'\]",
    ),
    "unknown controller": (
        TINY.replace('["mpc", "pid"]', '["mpc", "pd"]'),
        r"study.controllers: controller must be one of \[.*\], got 'pd'; did you mean 'pid'\?",
    ),
    "an actuator's controller": (
        TINY.replace('["mpc", "pid"]', '["mpc", "actuator-mpc"]'),
        r"study.controllers: 'actuator-mpc' commands an actuator \(pressures\), but a sweep runs",
    ),
    "a controller name with an underscore": (
        TINY.replace('["mpc", "pid"]', '["mpc", "constrained_mpc"]'),
        r"got 'constrained_mpc'; did you mean 'constrained-mpc'\?",
    ),
    "settings of a controller name with an underscore": (
        TINY + "\n[controllers.integral_mpc]\nki = 5.0\n",
        r"\[controllers.integral_mpc\]: controller must be one of \[.*\], got 'integral_mpc'; "
        r"did you mean 'integral-mpc'\?",
    ),
    "an unknown controller setting": (
        TINY + "\n[controllers.pid]\nkpp = 5.0\n",
        r"unknown key 'controllers.pid.kpp'; did you mean 'kp'\? \(valid keys: kp, ki, kd, "
        r"tau_min, tau_max\)",
    ),
    "constrained-mpc without limits": (
        TINY.replace('["mpc", "pid"]', '["constrained-mpc"]'),
        r"\[controllers.constrained-mpc\]: constrained-mpc needs input limits: give tau_min "
        r"and tau_max",
    ),
    "a controller grid value the controller refuses": (
        TINY.replace('"plant.mass_scale" = [0.8, 1.2]', '"pid.kp" = [4.0, -1.0]'),
        r"grid.pid.kp = -1.0: kp must be >= 0, got \[-1.0\]",
    ),
    "unknown integrator": (
        TINY.replace("seed = 3", 'seed = 3\nintegrator = "dp4"'),
        r"study.integrator: unknown integrator 'dp4'; did you mean 'dp5'\? "
        r"\(known: dp5, exprb43, radau\)",
    ),
    "integrator not a name": (
        TINY.replace("seed = 3", "seed = 3\nintegrator = 5"),
        r"study.integrator must be a str, got int 5",
    ),
    "an integrator that takes no physics_dt": (
        TINY.replace("seed = 3", 'seed = 3\nintegrator = "radau"'),
        r"integrator 'radau': integrator 'radau' chooses its own steps; physics_dt must be "
        r"None, got 0.0002 s",
    ),
    "physics_dt not dividing the control period": (
        DP5.replace("physics_dt = 2e-4", "physics_dt = 3e-4"),
        r"integrator 'dp5': physics_dt must divide control_dt",
    ),
    "unknown integrator on an axis": (
        TINY.replace('"plant.mass_scale" = [0.8, 1.2]', '"sim.integrator" = ["dp5", "rk4"]'),
        r"grid.sim.integrator: unknown integrator 'rk4'",
    ),
    "a drawn integrator": (
        MC.replace('"plant.mass_scale" =', '"sim.integrator" ='),
        r"monte_carlo.parameters.sim.integrator: only numeric parameters can be drawn",
    ),
    # A study whose points would all fail for one reason is refused before any runs.
    "an arm of another size than the reference": (
        TINY.replace(
            "seed = 3",
            "seed = 3\narm = {segments = ["
            + ", ".join(["{length = 0.05, mass = 0.02, stiffness = 0.07, damping = 0.003}"] * 3)
            + "]}",
        ),
        r"study.scenario: the ramp scenario, eq. \(50\), is for 2 segments, got an arm with 3",
    ),
    "t_final not a whole number of control periods": (
        TINY.replace("t_final = 0.05", "t_final = 0.0505"),
        r"study.t_final: t_final must be a whole number of control periods, got t_final = "
        r"0.0505 s and control_dt = 0.001 s",
    ),
    "a time that is not finite": (
        TINY.replace("t_final = 0.05", "t_final = inf"),
        r"study.t_final must be a finite number \(SI units\), got float inf",
    ),
    "a recording beyond the memory": (
        TINY.replace("t_final = 0.05", "t_final = 1e9"),
        r"study.t_final: the recording would need [0-9.]+ TiB",
    ),
    "a control period over its time budget": (
        # 5 periods: the whole run stays far below max_wall_time (60 min) even on a machine
        # ten times slower, so the per-period budget is the check that fires
        DP5.replace("physics_dt = 2e-4", "physics_dt = 1e-9").replace(
            "t_final = 0.05", "t_final = 0.005"
        ),
        r"integrator 'dp5': one control period would take about [0-9.]+ (s|min) of wall time "
        r"\(more than 1 s: Ctrl-C is served between periods\): 5 control periods x about "
        r"6e\+06 evaluations of the plant each \(dp5 at physics_dt = 1e-09 s\)",
    ),
    "an arm too ill-conditioned to integrate": (
        TINY.replace(
            "seed = 3",
            "seed = 3\narm = {segments = [{length = 1e-5, mass = 1e-6, "
            "stiffness = 0.07, damping = 0.003}, {length = 0.077, mass = 0.0251, "
            "stiffness = 0.07, damping = 0.0029}]}",
        ),
        r"study.arm: the arm's mass matrix M\(q0\) has condition number [0-9.e+]+, expected "
        r"<= 1e\+12",
    ),
    "a grid beyond the memory": (
        TINY.replace("num = 2", "num = 1000000000000"),
        r"grid.plant.stiffness_scale.num: 1000000000000 points would need [0-9.]+ [PT]iB but",
    ),
    "samples beyond the memory": (
        MC.replace("samples = 3", "samples = 1000000000000"),
        r"the study: 1000000000000 points would need [0-9.]+ [PT]iB but",
    ),
    "an axis wider than a float": (
        TINY.replace("start = 0.9, stop = 1.1", "start = -1e308, stop = 1e308"),
        r"grid.plant.stiffness_scale needs a finite stop - start",
    ),
    "a distribution wider than a float": (
        MC.replace("low = 0.7, high = 1.3", "low = -1e308, high = 1e308"),
        r"monte_carlo.parameters.plant.mass_scale: uniform needs a finite width high - low",
    ),
    "a draw outside the parameter's range": (
        MC.replace(
            '{distribution = "uniform", low = 0.7, high = 1.3}',
            '{distribution = "normal", mean = -1.0, std = 0.1}',
        ),
        r"monte_carlo.parameters.plant.mass_scale: sample 0 drew -[0-9.]+ from normal\(mean=-1, "
        r"std=0.1\), which the parameter refuses \(plant.mass_scale must be > 0, got -[0-9.]+\)",
    ),
    "a draw that overflows": (
        MC.replace(
            '{distribution = "uniform", low = 0.7, high = 1.3}',
            '{distribution = "lognormal", mean = 1000.0, sigma = 1.0}',
        ),
        r"monte_carlo.parameters.plant.mass_scale: sample 0 drew inf from lognormal\(mean=1000, "
        r"sigma=1\), which the parameter refuses \(plant.mass_scale must be finite, got inf\)",
    ),
    "a drawn physics step": (
        MC.replace('"plant.mass_scale" =', '"sim.physics_dt" ='),
        r"monte_carlo.parameters.sim.physics_dt: only plant and controller parameters can be "
        r"drawn",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_STUDIES))
def test_bad_study_file_is_one_line_naming_the_field_and_exit_2(tmp_path, capsys, case):
    text, message = BAD_STUDIES[case]
    path = write_study(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--serial"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert err.startswith(f"softmpc: error: {path}: ")
    with pytest.raises(ConfigError, match=message):
        sweep.load_study(path)
    assert not out.exists()


def test_the_arm_of_sweep_arm_is_the_one_validated(tmp_path, capsys):
    """--arm replaces the study's arm before the study is validated, not after: a pressure
    arm (commands in pascals) and a 3-segment arm (the ramp is for 2) are refused."""
    path = write_study(tmp_path, TINY)
    out = tmp_path / "out"
    for arm, message in (
        ("pneumatic_finger.toml", r"study.arm: this arm's segments carry a PressureLag actuator"),
        (
            "three_segment_arm.toml",
            r"the ramp scenario, eq. \(50\), is for 2 segments, got an arm "
            r"with 3",
        ),
    ):
        assert (
            main(["sweep", str(path), "--arm", str(ROOT / "models" / arm), "--out", str(out)]) == 2
        )
        line = capsys.readouterr().err.strip()
        assert line.startswith(f"softmpc: error: {path}: "), line
        with pytest.raises(ConfigError, match=message):
            sweep.load_study(path, arm=load_arm(ROOT / "models" / arm))
    assert not out.exists()
    paper = sweep.load_study(path, arm=load_arm(ROOT / "models" / "paper_arm.toml"))
    assert paper.arm == sweep.load_study(path).arm


# ---- the integrator field ---------------------------------------------------------------


def test_integrator_field_defaults_to_simulates_default_and_reaches_simulate():
    from softmpc.analysis.metrics import compute_metrics
    from softmpc.model.dynamics import CurvatureDynamics
    from softmpc.references import paper_ramp
    from softmpc.sim.loop import simulate

    assert study().integrator is None
    s = study(DP5)
    assert s.integrator == "dp5"
    assert s.fingerprint() != study().fingerprint()  # a journal records which integrator
    point = s.points()[1]  # pid, mass x 0.8, stiffness x 0.9
    row = sweep.run_point(s, point)
    plant = CurvatureDynamics(s.arm.scaled(mass=0.8, stiffness=0.9))
    pid = CONTROLLERS.build("pid", plant, dt=1e-3)
    for integrator in ("dp5", None):
        result = simulate(
            plant, pid, paper_ramp, t_final=0.05, integrator=integrator, physics_dt=2e-4
        )
        rms = compute_metrics(result)["curvature_error_rms_rad"]
        if integrator == "dp5":
            np.testing.assert_allclose(row["curvature_error_rms_rad"], rms, rtol=0, atol=0)
        else:  # the default (exprb43) integrates differently: close, not equal
            assert row["curvature_error_rms_rad"] != rms
            np.testing.assert_allclose(row["curvature_error_rms_rad"], rms, rtol=1e-3)


def test_shipped_studies_load_and_name_dp5():
    grid = sweep.load_study(ROOT / "scripts" / "studies" / "robustness_grid.toml")
    assert [n for n, _ in grid.grid] == ["plant.mass_scale", "plant.stiffness_scale"]
    for _, values in grid.grid:  # {start, stop, num} gives clean decimals, not 0.79999...
        assert values == (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
    assert set(grid.controllers) == {"mpc", "pid"}
    assert (grid.integrator, grid.physics_dt) == ("dp5", 2e-4)
    mc = sweep.load_study(ROOT / "scripts" / "studies" / "monte_carlo.toml")
    assert mc.samples == 200
    assert mc.n_points == 200 * len(mc.controllers)
    assert (mc.integrator, mc.physics_dt) == ("dp5", None)


# ---- arms -------------------------------------------------------------------------------


def test_study_arm_from_a_file_relative_to_the_study_or_inline(tmp_path):
    from softmpc.io.arm_file import load_arm

    arm_text = """
[[segments]]
length = 0.067
mass = 0.030
stiffness = 0.068
damping = 0.0029

[[segments]]
length = 0.077
mass = 0.035
stiffness = 0.070
damping = 0.0029
"""
    (tmp_path / "arms").mkdir()
    write_study(tmp_path / "arms", arm_text, "heavy.toml")
    path = write_study(
        tmp_path, TINY.replace('name = "tiny"', 'name = "tiny"\narm = "arms/heavy.toml"')
    )
    s = sweep.load_study(path)
    assert s.arm == load_arm(tmp_path / "arms" / "heavy.toml")
    np.testing.assert_allclose(s.arm.masses, [0.030, 0.035], rtol=0, atol=0)
    assert s.fingerprint() != study().fingerprint()
    inline = study(
        TINY.replace(
            'name = "tiny"',
            'name = "tiny"\narm = {segments = [{length = 0.1, mass = 0.02, stiffness = 0.07, '
            "damping = 0.003}, {length = 0.1, mass = 0.02, stiffness = 0.07, damping = 0.003}]}",
        )
    )
    np.testing.assert_allclose(inline.arm.lengths, [0.1, 0.1], rtol=0, atol=0)
    with pytest.raises(ConfigError, match=r"study.arm: unknown key 'segments\[0\].mas'"):
        study(TINY.replace('name = "tiny"', 'name = "tiny"\narm = {segments = [{mas = 1}]}'))


# ---- controllers and their parameters ---------------------------------------------------


def test_controller_parameters_come_from_the_registry_defaults():
    torque = {n: e for n, e in CONTROLLERS.items() if "actuator" not in e.tags}
    for name, entry in torque.items():
        for key, default in entry.defaults.items():
            if isinstance(default, float):
                assert f"{name}.{key}" in sweep.PARAMETERS
            if isinstance(default, tuple):
                assert {f"{name}.{key}", f"{name}.{key}_scale"} <= set(sweep.PARAMETERS)
        assert {f"{name}.tau_min", f"{name}.tau_max"} <= set(sweep.PARAMETERS)
    assert "mpc.horizon" not in sweep.PARAMETERS  # integer settings are set, not swept
    own = {p.target for p in sweep.PARAMETERS.values()} - {"plant", "sim"}
    assert own == set(torque)  # the actuator's controllers command pressures: not swept
    # A study's settings start from the registry's defaults (the paper's for mpc and pid).
    assert sweep.controller_settings("pid", {}, {}) == dict(CONTROLLERS["pid"].defaults)
    settings = sweep.controller_settings("mpc", {"horizon": 3}, {"mpc.psi_q_scale": 2.0})
    assert settings["horizon"] == 3
    np.testing.assert_allclose(
        settings["psi_q"], 2.0 * np.asarray(CONTROLLERS["mpc"].defaults["psi_q"]), rtol=1e-15
    )


def test_a_parameter_reaches_only_the_controller_it_names():
    from softmpc.model.dynamics import CurvatureDynamics

    dyn = CurvatureDynamics(sweep.Study().arm)
    limits = {"tau_min": -10.0, "tau_max": 10.0}
    values = {
        "mpc.psi_tau_scale": 2.0,
        "mpc.psi_q": 300.0,
        "constrained-mpc.psi_q": 200.0,
        "integral-mpc.psi_q": 100.0,
    }

    def build(name, vals, overrides=None):
        return sweep.build_controller(
            name, dyn, control_dt=1e-3, overrides=overrides or {}, values=vals
        )

    base, scaled = build("mpc", {}), build("mpc", values)
    np.testing.assert_allclose(scaled.psi_tau, 2.0 * base.psi_tau, rtol=1e-15, atol=0)
    np.testing.assert_allclose(scaled.psi_q, 300.0 * np.eye(4), rtol=1e-15, atol=0)
    constrained = build("constrained-mpc", values, limits)
    np.testing.assert_allclose(constrained.psi_q, 200.0 * np.eye(4), rtol=1e-15, atol=0)
    np.testing.assert_allclose(constrained.psi_tau, base.psi_tau, rtol=1e-15, atol=0)
    np.testing.assert_allclose(constrained.tau_max, [10.0, 10.0], rtol=0, atol=0)
    inner = build("integral-mpc", values).mpc
    np.testing.assert_allclose(inner.psi_q, 100.0 * np.eye(4), rtol=1e-15, atol=0)


# ---- what importing the package imports -------------------------------------------------


def test_importing_the_sweep_package_imports_no_dask_pyarrow_or_matplotlib():
    code = (
        "import sys\n"
        "from softmpc.studies import sweep\n"
        "sweep.load_study('scripts/studies/robustness_grid.toml')\n"
        "heavy = sorted(m for m in sys.modules "
        "if m.split('.')[0] in ('dask', 'distributed', 'pyarrow', 'matplotlib'))\n"
        "print(heavy)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"
