"""The softmpc command: each subcommand through main([...]), exit codes, one-line errors,
atomic output (nothing half-written), refusal to overwrite."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_helpers import error_line, stderr_line

import softmpc.analysis.plots
import softmpc.cli.reproduce
import softmpc.controllers
import softmpc.studies
import softmpc.studies.actuation
import softmpc.studies.extended
import softmpc.studies.grid
import softmpc.studies.nmpc
import softmpc.studies.paper.study
import softmpc.studies.run
from softmpc import PAPER_ARM, build_urdf
from softmpc.analysis.metrics import compute_metrics
from softmpc.analysis.plots import PAPER_FIGURES
from softmpc.cli import get_argument_parser, main
from softmpc.cli.app import COMMANDS
from softmpc.cli.common import Progress
from softmpc.controllers import CONTROLLERS
from softmpc.errors import InvalidParameterError
from softmpc.io.arm_file import load_arm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.sim.integrators import INTEGRATORS
from softmpc.sim.integrators.dp5 import max_stable_step
from softmpc.sim.result import SimulationResult

MODELS = Path(__file__).resolve().parents[2] / "models"
T_SHORT = "0.05"
MODEL_FLAGS = ("--no-replay", "--no-extended", "--no-actuation", "--no-nmpc")
"""Every study but the paper's switched off, and its replays."""
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _without(*names: str) -> list[str]:
    """The studies softmpc reproduce runs by default, but those named."""
    return [n for n in softmpc.studies.STUDIES.names(softmpc.studies.REPRODUCE) if n not in names]


# ---- reproduce ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str]:
    out = tmp_path_factory.mktemp("repro") / "results"
    # A module-scoped fixture cannot use capsys: capture by redirection.
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["reproduce", "--out", str(out), "--t-final", T_SHORT])
    return out, code, stdout.getvalue() + "\0" + stderr.getvalue()


@pytest.fixture(scope="module")
def paper_only(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The output folder of ``softmpc reproduce`` with every study switched off but the
    paper's (MODEL_FLAGS), for 0.01 s: what each study's switch leaves out."""
    out = tmp_path_factory.mktemp("paper-only") / "r"
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["reproduce", "--out", str(out), "--t-final", "0.01", *MODEL_FLAGS])
    assert code == 0
    return out


def test_reproduce_writes_every_file(reproduced: tuple[Path, int, str]) -> None:
    out, code, output = reproduced
    stdout, stderr = output.split("\0")
    assert code == 0
    assert stderr == ""  # no progress bar when not on a terminal
    expected = {*PAPER_FIGURES.values(), "metrics.json", "metrics.md", "runs"}
    expected |= {"replay_ramp_mpc.html", "replay_sine_mpc.html", "extended_comparison.png"}
    expected |= {"actuation_lag_rms.png", "actuation_pressures_20ms.png", "actuation_valve.png"}
    expected |= {"nmpc_grasp.png", "nmpc_tracking.png"}
    assert set(_listing(out)) == expected
    assert _listing(out / "runs") == [
        "ramp_mpc.npz",
        "ramp_pid.npz",
        "sine_mpc.npz",
        "sine_pid.npz",
    ]
    for name in PAPER_FIGURES.values():
        assert (out / name).read_bytes()[:8] == PNG_SIGNATURE
        assert name in stdout
    for scenario in ("ramp", "sine"):
        html = (out / f"replay_{scenario}_mpc.html").read_text(encoding="utf-8")
        assert html.lstrip().lower().startswith("<!doctype html")
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no leftovers


def test_reproduce_metrics_json(reproduced: tuple[Path, int, str]) -> None:
    out, _, _ = reproduced
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    settings = doc["settings"]
    assert settings["control_dt"] == 1e-3
    assert settings["t_final"] == float(T_SHORT)
    assert settings["controllers"]["mpc"]["psi_q"] == [800.0, 100.0]
    assert settings["controllers"]["pid"] == {"kp": 4.0, "ki": 1.0, "kd": 0.0}
    assert settings["arm"]["segments"][1]["mass"] == PAPER_ARM.segments[1].mass
    assert doc["paper"]["ramp"]["mpc"]["tip_error_final_mm"] == [0.071, 0.038]
    assert doc["paper"]["ramp"]["pid"]["tip_error_final_mm"] == [0.272, 0.556]
    assert doc["paper"]["target_tip_mm_eq1"] == [2.087, 141.397]
    assert settings["actuator"] == softmpc.studies.paper.TORQUE_INPUT  # torques, u = τ
    np.testing.assert_allclose(
        doc["target_tip_mm"]["paper_eq1_literal"], [2.087, 141.397], atol=5e-4
    )
    for scenario in ("ramp", "sine"):
        for ctrl in ("mpc", "pid"):
            m = doc["scenarios"][scenario][ctrl]
            assert len(m["tip_error_final_mm"]) == 2
            assert len(m["curvature_error_final_rad"]) == 2
            assert isinstance(m["curvature_error_rms_rad"], float)
            assert len(m["tau_max_abs"]) == 2
            # The numbers are those of the saved runs.
            run = SimulationResult.load_npz(out / "runs" / f"{scenario}_{ctrl}.npz")
            again = compute_metrics(run)
            np.testing.assert_allclose(
                m["tip_error_final_mm"], again["tip_error_final_mm"], rtol=1e-12
            )
            np.testing.assert_allclose(m["tau_max_abs"], again["tau_max_abs"], rtol=1e-12)
            assert run.t[-1] == pytest.approx(float(T_SHORT), rel=1e-12)


def test_reproduce_metrics_markdown(reproduced: tuple[Path, int, str]) -> None:
    out, _, stdout = reproduced
    md = (out / "metrics.md").read_text(encoding="utf-8")
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert md in stdout
    rows = {
        tuple(cell.strip() for cell in line.strip("|").split("|")[:2]): line
        for line in md.splitlines()
        if line.startswith("| ramp") or line.startswith("| sine")
    }
    assert set(rows) == {("ramp", "MPC"), ("ramp", "PID"), ("sine", "MPC"), ("sine", "PID")}
    assert "| 0.071, 0.038 |" in rows[("ramp", "MPC")]
    assert "| 0.272, 0.556 |" in rows[("ramp", "PID")]
    assert "not reported" in rows[("sine", "MPC")]
    dx, dy = doc["scenarios"]["ramp"]["pid"]["tip_error_final_mm"]
    assert f"| {dx:.3f}, {dy:.3f} |" in rows[("ramp", "PID")]


def test_reproduce_extended_comparison(reproduced: tuple[Path, int, str], paper_only: Path) -> None:
    """The extended comparison: figure, metrics.json key, metrics.md."""
    out, _, _ = reproduced
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    extended = doc["extended"]
    assert list(extended["cases"]) == list(softmpc.studies.extended.CASES)
    for runs in extended["cases"].values():
        assert list(runs) == list(softmpc.studies.extended.COMPARISON_CONTROLLERS)
    assert extended["settings"]["t_final"] == float(T_SHORT)
    md = (out / "metrics.md").read_text(encoding="utf-8")
    assert softmpc.studies.extended.comparison_markdown(extended) in md
    assert (out / "extended_comparison.png").read_bytes()[:8] == PNG_SIGNATURE
    assert "extended" not in json.loads((paper_only / "metrics.json").read_text(encoding="utf-8"))
    assert not (paper_only / "extended_comparison.png").exists()
    runs = len(softmpc.studies.extended.CASES) * len(
        softmpc.studies.extended.COMPARISON_CONTROLLERS
    )
    paper = softmpc.studies.step_count(_without("extended"), replays=False)
    assert softmpc.studies.step_count(replays=False) == paper + runs + 1


def test_reproduce_actuation_study(reproduced: tuple[Path, int, str], paper_only: Path) -> None:
    """The quick actuation study: metrics.json's actuation key, its section of metrics.md."""
    out, _, _ = reproduced
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    actuation = doc["actuation"]
    assert actuation["preset"] == "quick"
    assert actuation["lag"]["settings"]["lags_s"] == [0.0, 0.02, 0.05]
    assert list(actuation["lag"]["scenarios"]) == ["ramp"]
    assert list(actuation["lag"]["scenarios"]["ramp"]) == list(softmpc.controllers.CONTROLLERS)
    assert actuation["valve"]["settings"]["supplies_Pa"] == [250e3]
    md = (out / "metrics.md").read_text(encoding="utf-8")
    assert softmpc.studies.actuation.actuation_markdown(actuation) in md
    assert md.endswith(softmpc.studies.nmpc.nmpc_markdown(doc["nmpc"]))
    assert "actuation" not in json.loads((paper_only / "metrics.json").read_text(encoding="utf-8"))
    assert not list(paper_only.glob("actuation_*.png"))
    runs = softmpc.studies.actuation.preset_runs("quick")
    paper = softmpc.studies.step_count(_without("actuation"), replays=False)
    assert softmpc.studies.step_count(replays=False) == paper + runs + 1


def test_reproduce_nmpc_study(reproduced: tuple[Path, int, str], paper_only: Path) -> None:
    """The NonlinearMPC study: metrics.json's nmpc key, its figures; --no-nmpc skips it."""
    out, _, _ = reproduced
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    nmpc = doc["nmpc"]
    assert set(nmpc["scenarios"]) == {"ramp", "grasp", "lag"}
    assert nmpc["settings"]["t_final"] == float(T_SHORT)
    assert nmpc["wall_time_s"]["ramp"]["mpc"] is None  # the reproduction's run, not repeated
    for name in ("nmpc_grasp.png", "nmpc_tracking.png"):
        assert (out / name).read_bytes()[:8] == PNG_SIGNATURE
    assert "nmpc" not in json.loads((paper_only / "metrics.json").read_text(encoding="utf-8"))
    assert not list(paper_only.glob("nmpc_*.png"))
    paper = softmpc.studies.step_count(_without("nmpc"), replays=False)
    runs = softmpc.studies.nmpc.NMPC_RUNS
    assert softmpc.studies.step_count(replays=False) == paper + runs + 1


def test_reproduce_is_its_studies_in_order(reproduced: tuple[Path, int, str]) -> None:
    """metrics.json is the union of the studies' documents (each owns its keys) and
    metrics.md their Markdown sections, in registration order."""
    out, _, _ = reproduced
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    md = (out / "metrics.md").read_text(encoding="utf-8")
    studies = softmpc.studies.STUDIES
    owned = {
        "paper": ["settings", "paper", "scenarios", "wall_time_s", "target_tip_mm"],
        "extended": ["extended"],
        "actuation": ["actuation"],
        "nmpc": ["nmpc"],
    }
    assert list(owned) == _without()
    assert list(doc) == [key for keys in owned.values() for key in keys]
    sections = [studies[name].markdown({k: doc[k] for k in keys}) for name, keys in owned.items()]
    assert md == "\n".join(sections)


@pytest.mark.parametrize("before", [True, False], ids=["arm-first", "arm-after"])
@pytest.mark.parametrize("skip", [(), MODEL_FLAGS], ids=["every-study", "paper-only"])
def test_reproduce_refuses_an_actuated_arm_however_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], before: bool, skip: tuple[str, ...]
) -> None:
    """The paper's torque studies refuse an arm with pressure chambers before any run,
    whether --arm comes before or after the command and whichever studies run."""
    arm = ["--arm", str(MODELS / "pneumatic_finger.toml")]
    out = tmp_path / "r"
    argv = ["reproduce", "--out", str(out), "--t-final", "0.01", *skip]
    assert main([*arm, *argv] if before else [*argv, *arm]) == 2
    line = error_line(capsys)
    assert line.startswith("softmpc: error: softmpc reproduce's paper study runs torque ")
    assert "carry a PressureLag actuator" in line
    assert not out.exists()
    assert _listing(tmp_path) == []  # nothing staged either


def test_reproduce_refuses_an_actuated_arm_from_python(tmp_path: Path) -> None:
    arm = load_arm(MODELS / "pneumatic_finger.toml")
    for studies in (None, ["paper"], ["extended"], ["nmpc"]):
        with pytest.raises(InvalidParameterError, match="carry a PressureLag actuator"):
            softmpc.studies.reproduce(tmp_path / "r", arm=arm, t_final=0.01, studies=studies)
    assert _listing(tmp_path) == []


def test_reproduce_switches_come_from_the_registry(capsys: pytest.CaptureFixture[str]) -> None:
    """--no-<name> for each study tagged reproduce, --<name> for the others, and each
    study's own switches (mutually exclusive with its --no-<name>)."""
    parser = get_argument_parser()
    assert main(["reproduce", "--help"]) == 0
    text = capsys.readouterr().out
    for name, study in softmpc.studies.STUDIES.items():
        flag = f"--no-{name}" if softmpc.studies.REPRODUCE in study.tags else f"--{name}"
        assert flag in text, flag
        for switch in study.switches:
            assert f"--{switch}" in text
    args = parser.parse_args(["reproduce", "--no-extended", "--full-actuation", "--hybrid"])
    studies, options = softmpc.cli.reproduce.studies_from_args(args)
    assert studies == ["paper", "actuation", "nmpc", "hybrid"]
    assert options == {"actuation": {"preset": "full"}}
    assert softmpc.cli.reproduce.studies_from_args(parser.parse_args(["reproduce"])) == (
        _without(),
        {},
    )
    assert main(["reproduce", "--no-actuation", "--full-actuation"]) == 2
    assert "not allowed with argument --no-actuation" in error_line(capsys)


def test_reproduce_needs_a_study(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["reproduce", "--out", str(tmp_path / "r"), "--no-paper", *MODEL_FLAGS[1:]]
    assert main(argv) == 2
    assert "reproduce needs at least one study of ['paper'," in error_line(capsys)
    assert _listing(tmp_path) == []


def test_reproduce_refuses_existing_folder_then_force_replaces(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "keep.txt").write_text("mine", encoding="utf-8")
    # The paper's study alone: staging and replacing the folder does not depend on the
    # studies (test_reproduce_writes_every_file runs them all).
    args = ["reproduce", "--out", str(out), "--t-final", "0.01", *MODEL_FLAGS]
    assert main(args) == 2
    line = error_line(capsys)
    assert str(out) in line
    assert "exists already" in line
    assert "--force" in line
    assert _listing(out) == ["keep.txt"]
    assert main([*args, "--force"]) == 0
    assert "keep.txt" not in _listing(out)
    assert "metrics.json" in _listing(out)
    assert _listing(tmp_path) == ["results"]


@pytest.mark.parametrize(
    ("module", "target"),
    [
        (softmpc.analysis.plots, "save_figure"),
        (softmpc.studies.paper.study, "paper_document"),
        (softmpc.studies.grid, "run_scenario"),
    ],
)
def test_reproduce_failure_leaves_nothing(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    module: Any,
    target: str,
) -> None:
    original = getattr(module, target)
    calls = {"n": 0}

    def failing(*args: Any, **kwargs: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 3:  # after some output (or runs) exist already
            raise RuntimeError(f"{target} failed")
        return original(*args, **kwargs)

    monkeypatch.setattr(module, target, failing)
    fresh = tmp_path / "fresh"
    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "metrics.json").write_text("{}", encoding="utf-8")
    # The paper's study alone: the studies run before any is written, and the paper's is
    # written first, so each failure strikes with the same files staged as with them all.
    for out, extra in ((fresh, []), (existing, ["--force"])):
        calls["n"] = 0 if target != "paper_document" else 2
        code = main(["reproduce", "--out", str(out), "--t-final", "0.02", *MODEL_FLAGS, *extra])
        assert code == 1
        line = stderr_line(capsys)
        assert f"RuntimeError: {target} failed" in line
        assert "--debug" in line
    assert _listing(tmp_path) == ["existing"]
    assert _listing(existing) == ["metrics.json"]
    assert (existing / "metrics.json").read_text(encoding="utf-8") == "{}"


def test_progress_bar_on_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    labels: list[str] = []
    step = Progress.step

    def record(self: Any, label: str) -> None:
        labels.append(label)
        step(self, label)

    monkeypatch.setattr(softmpc.cli.reproduce, "progress_wanted", lambda: True)
    monkeypatch.setattr(Progress, "step", record)
    argv = ["reproduce", "--out", str(tmp_path / "r"), "--t-final", "0.01", "--no-replay"]
    assert main([*argv, "--no-extended", "--no-actuation", "--no-nmpc"]) == 0
    err = capsys.readouterr().err
    assert "0/6" in err  # the bar, on stderr, with the total of steps
    assert "ramp/pid" in err
    assert labels == ["ramp/mpc", "ramp/pid", "sine/mpc", "sine/pid", "paper outputs", "metrics"]


def test_reproduce_ctrl_c_leaves_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupted(*args: Any, **kwargs: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(softmpc.studies.paper.study, "paper_document", interrupted)
    # The paper's study alone (as in test_reproduce_failure_leaves_nothing).
    argv = ["reproduce", "--out", str(tmp_path / "r"), "--t-final", "0.01", *MODEL_FLAGS]
    assert main(argv) == 130
    assert stderr_line(capsys) == "softmpc: interrupted"
    assert _listing(tmp_path) == []  # the figures written so far went with the staged folder


def test_unwritable_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("", encoding="utf-8")
    out = blocker / "results"
    assert main(["reproduce", "--out", str(out), "--t-final", T_SHORT]) == 2
    line = error_line(capsys)
    assert line == f"softmpc: error: cannot write --out {out}: {blocker} is not a folder"


# ---- run ---------------------------------------------------------------------------------


def test_run_prints_metrics_and_saves(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    html = tmp_path / "replay.html"
    argv = ["run", "--scenario", "ramp", "--controller", "mpc", "--t-final", T_SHORT]
    assert main([*argv, "--out", str(out), "--html", str(html)]) == 0
    stdout = capsys.readouterr().out
    run = SimulationResult.load_npz(out / "ramp_mpc.npz")
    metrics = json.loads(stdout[stdout.index("{") : stdout.rindex("}") + 1])
    np.testing.assert_allclose(
        metrics["tip_error_final_mm"], compute_metrics(run)["tip_error_final_mm"], rtol=1e-12
    )
    assert _listing(out) == [
        "control_input.png",
        "curvature_error.png",
        "curvature_segment1.png",
        "curvature_segment2.png",
        "objective.png",
        "ramp_mpc.npz",
        "tip_path.png",
    ]
    assert html.read_text(encoding="utf-8").lstrip().lower().startswith("<!doctype html")
    # Existing outputs are refused before simulating, replaced with --force.
    assert main([*argv, "--out", str(out)]) == 2
    assert "--force" in error_line(capsys)
    assert main([*argv, "--html", str(html), "--force"]) == 0


def test_run_pid_has_no_objective_figure(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["run", "--scenario", "sine", "--controller", "pid", "--t-final", "0.02"]
    assert main([*argv, "--out", str(out)]) == 0
    assert "objective.png" not in _listing(out)
    assert "sine_pid.npz" in _listing(out)


@pytest.mark.parametrize("name", CONTROLLERS.names())
def test_run_every_registered_controller(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Every registered controller runs through ``softmpc run --controller NAME``; one that
    needs limits gets them from --tau-limit and refuses to run without; one that commands
    an actuator (tag ``actuator``) runs on the finger's pressure chambers."""
    argv = ["run", "--scenario", "ramp", "--controller", name, "--t-final", T_SHORT]
    if "actuator" in CONTROLLERS[name].tags:
        argv = ["--arm", str(MODELS / "pneumatic_finger.toml"), *argv]
    if "needs-limits" in CONTROLLERS[name].tags:
        assert main(argv) == 2
        assert error_line(capsys) == (
            f"softmpc: error: --controller {name} needs input limits: give --tau-limit LIMIT "
            "(|τ_i| <= LIMIT [N·m])"
        )
        argv += ["--tau-limit", "0.1"]
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    assert stdout.startswith(f"ramp / {name}, t_final = {T_SHORT} s:")
    metrics = json.loads(stdout[stdout.index("{") : stdout.rindex("}") + 1])
    assert len(metrics["tip_error_final_mm"]) == 2


@pytest.mark.parametrize("arm", ["pneumatic_finger.toml", "valve_finger.toml"])
def test_run_gives_a_controller_that_needs_limits_the_chambers_torque_box(
    arm: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """On an arm with chambers, a controller tagged needs-limits takes the chambers' torque
    box (docs/actuation.md): run no longer asks for --tau-limit there."""
    for name in CONTROLLERS.names("needs-limits"):
        argv = ["--arm", str(MODELS / arm), "run", "--scenario", "ramp", "--controller", name]
        assert main([*argv, "--t-final", "0.01"]) == 0, capsys.readouterr().err
        stdout = capsys.readouterr().out
        metrics = json.loads(stdout[stdout.index("{") : stdout.rindex("}") + 1])
        assert np.isfinite(metrics["curvature_error_rms_rad"])


def test_run_tau_limit_reaches_the_controller(tmp_path: Path) -> None:
    """--tau-limit limits every input (AnalyticMPC, which has no limits of its own, is
    clipped); the registry's limits themselves are tested in test_registry.py."""
    out = tmp_path / "run"
    argv = ["run", "--scenario", "ramp", "--controller", "mpc", "--t-final", "0.02"]
    assert main([*argv, "--tau-limit", "0.05", "--out", str(out)]) == 0
    tau = SimulationResult.load_npz(out / "ramp_mpc.npz").tau
    assert np.max(np.abs(tau)) == pytest.approx(0.05, rel=1e-12)  # the MPC hits the limit


def test_run_integrator_choice(tmp_path: Path) -> None:
    """--integrator NAME reaches simulate: the run records it; without it, the default."""
    argv = ["run", "--scenario", "ramp", "--controller", "pid", "--t-final", "0.01"]
    for name in INTEGRATORS:
        assert main([*argv, "--integrator", name, "--out", str(tmp_path / name)]) == 0
        assert SimulationResult.load_npz(tmp_path / name / "ramp_pid.npz").integrator == name
    assert main([*argv, "--out", str(tmp_path / "default")]) == 0
    default = SimulationResult.load_npz(tmp_path / "default" / "ramp_pid.npz")
    assert (
        default.integrator
        == softmpc.studies.run.run_scenario("ramp", "pid", t_final=0.01).integrator
    )


def test_unknown_controller_lists_the_registered_ones(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("run", "view"):
        assert main([command, "--scenario", "ramp", "--controller", "lqr"]) == 2
        line = error_line(capsys)
        assert "argument --controller: invalid choice: 'lqr'" in line
        for name in CONTROLLERS:
            assert f"'{name}'" in line


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["run", "--scenario", "stairs", "--controller", "mpc"], "invalid choice: 'stairs'"),
        (["run", "--scenario", "ramp", "--controller", "lqr"], "invalid choice: 'lqr'"),
        (["run", "--scenario", "ramp"], "the following arguments are required: --controller"),
        (["run", "--scenario", "ramp", "--controller", "pid", "--t-final", "-1"], "> 0"),
        (["run", "--scenario", "ramp", "--controller", "pid", "--t-final", "x"], "'x'"),
        (["run", "--scenario", "ramp", "--controller", "pid", "--tau-limit", "0"], "> 0"),
        (["run", "--scenario", "ramp", "--controller", "pid", "--integrator", "rk4"], "'rk4'"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
        ([], "required: COMMAND"),
    ],
)
def test_bad_usage_is_one_line_exit_2(
    argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    line = error_line(capsys)
    assert "error:" in line
    assert fragment in line


def test_scenario_needs_two_segments(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--scenario", "sine", "--controller", "pid", "--t-final", "0.01"]
    assert main([*argv, "--arm", str(MODELS / "three_segment_arm.toml")]) == 2
    line = error_line(capsys)
    assert line == (
        "softmpc: error: the sine scenario (eq. (52)) is for 2 segments, got an arm with 3"
    )


def test_bad_physics_step_is_input_error(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--scenario", "ramp", "--controller", "pid", "--t-final", "0.01"]
    assert main([*argv, "--physics-dt", "3e-4"]) == 2
    line = error_line(capsys)
    assert "physics_dt = 0.0003 s" in line
    assert "control_dt = 0.001 s" in line


def test_internal_error_exit_1_and_debug_traceback(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def boom(*args: Any, **kwargs: Any) -> Any:
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(softmpc.studies.run, "run_scenario", boom)
    argv = ["run", "--scenario", "ramp", "--controller", "pid"]
    assert main(argv) == 1
    line = stderr_line(capsys)
    assert line == (
        "softmpc: internal error: ZeroDivisionError: boom "
        "(run again with --debug for the traceback)"
    )
    assert main([*argv, "--debug"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err
    assert "ZeroDivisionError: boom" in err


# ---- --arm -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (
            "[[segments]]\nlength = 0.067\nmas = 0.02\nstiffness = 0.07\ndamping = 0.003\n",
            "unknown key 'segments[0].mas'; did you mean 'mass'?",
        ),
        (
            "[[segments]]\nlength = 0.067\nmass = 0.02\n",
            "segments[0] is missing stiffness, damping",
        ),
        (
            '[[segments]]\nlength = "67 mm"\nmass = 0.02\nstiffness = 0.07\ndamping = 0.003\n',
            "segments[0].length must be a number in SI units [m], got the string '67 mm'",
        ),
        ("[[segments]\nlength = 0.067\n", "invalid TOML"),
    ],
)
@pytest.mark.parametrize("command", ["info", "urdf"])
def test_malformed_arm_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, fragment: str, command: str
) -> None:
    path = tmp_path / "arm.toml"
    path.write_text(text, encoding="utf-8")
    assert main([command, "--arm", str(path)]) == 2
    line = error_line(capsys)
    assert line.startswith(f"softmpc: error: {path}: ")
    assert fragment in line


def test_missing_arm_file_and_debug(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "nope.toml"
    assert main(["--arm", str(path), "info"]) == 2
    assert error_line(capsys) == f"softmpc: error: {path}: arm file not found"
    assert main(["--debug", "info", "--arm", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err
    assert "ConfigError" in err


# ---- urdf and info -------------------------------------------------------------------------


def test_urdf_stdout_equals_build_urdf(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["urdf"]) == 0
    assert capsys.readouterr().out == build_urdf(PAPER_ARM)


def test_urdf_of_arm_file_to_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    arm_file = MODELS / "three_segment_arm.toml"
    out = tmp_path / "arm.urdf"
    assert main(["urdf", "--arm", str(arm_file), "--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == build_urdf(load_arm(arm_file))
    assert main(["urdf", "--out", str(out)]) == 2
    assert "exists already" in error_line(capsys)
    assert main(["urdf", "--out", str(out), "--force"]) == 0
    assert out.read_text(encoding="utf-8") == build_urdf(PAPER_ARM)


def test_info_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", "--arm", str(MODELS / "three_segment_arm.toml")]) == 0
    out = capsys.readouterr().out
    arm = load_arm(MODELS / "three_segment_arm.toml")
    dyn = CurvatureDynamics(arm)
    assert "rigid RPPR equivalent DOFs (4n): 12" in out
    for row in dyn.mass_matrix(np.zeros(3)):
        assert "  ".join(f"{x:12.6e}" for x in row) in out
    assert f"physics step at q = 0: {max_stable_step(dyn, np.zeros(3)):.4g} s" in out
    table = [
        r for r in (line.split() for line in out.splitlines()) if len(r) == 6 and r[0].isdigit()
    ]
    assert [float(r[1]) for r in table] == [0.06, 0.05, 0.04]


def test_info_names_the_actuator(capsys: pytest.CaptureFixture[str]) -> None:
    """The actuator line: the tendons' box and each tendon's offsets and μ; the chambers'
    box; the ideal torque input."""
    assert main(["info", "--arm", str(MODELS / "tendon_finger.toml")]) == 0
    out = capsys.readouterr().out
    assert "actuator: Tendons, 4 commands in [0, 20] [N], 4 states" in out
    assert "tendon 4: offsets [-0.006, -0.006] m, μ = 0.1" in out
    assert main(["info", "--arm", str(MODELS / "pneumatic_finger.toml")]) == 0
    assert (
        "actuator: PressureLag, 2 commands in [0, 150000] [Pa], 2 states" in capsys.readouterr().out
    )
    assert main(["info"]) == 0
    assert "actuator: none (the ideal torque input" in capsys.readouterr().out


def test_info_paper_arm_says_one_millisecond_is_unstable(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    step = max_stable_step(CurvatureDynamics(PAPER_ARM), np.zeros(2))
    assert step < 1e-3
    assert "the paper's 1 ms step is unstable" in out


# ---- view ----------------------------------------------------------------------------------


class _FakeViewer:
    """Stands in for LiveViewer (no server): records play() and can raise Ctrl-C."""

    interrupt = False
    played: list[tuple[Any, float, bool]] = []  # noqa: RUF012  (class-level record)

    def __init__(self, arm: Any, **kwargs: Any) -> None:
        self.url = "http://127.0.0.1:7000/static/"
        self.closed = False

    def __enter__(self) -> _FakeViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.closed = True

    def play(self, result: Any, speed: float = 1.0, loop: bool = False) -> None:
        type(self).played.append((result, speed, loop))
        if type(self).interrupt:
            raise KeyboardInterrupt


@pytest.mark.parametrize(("interrupt", "code"), [(False, 0), (True, 130)])
def test_view_plays_and_ctrl_c_is_clean(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    interrupt: bool,
    code: int,
) -> None:
    import softmpc.viz.live

    monkeypatch.setattr(_FakeViewer, "interrupt", interrupt)
    monkeypatch.setattr(_FakeViewer, "played", [])
    monkeypatch.setattr(softmpc.viz.live, "LiveViewer", _FakeViewer)
    argv = ["view", "--scenario", "sine", "--controller", "pid", "--t-final", "0.01", "--loop"]
    assert main(argv) == code
    captured = capsys.readouterr()
    assert "http://127.0.0.1:7000/static/" in captured.out
    assert "Traceback" not in captured.err
    ((result, speed, loop),) = _FakeViewer.played
    assert (speed, loop) == (1.0, True)
    assert result.t[-1] == pytest.approx(0.01, rel=1e-12)


# ---- structure -----------------------------------------------------------------------------


def test_every_registered_command_has_help() -> None:
    parser = get_argument_parser()
    help_text = parser.format_help()
    for name in COMMANDS:
        assert name in help_text
    assert set(COMMANDS) == {
        "reproduce",
        "run",
        "urdf",
        "info",
        "view",
        "sweep",
        "bench",
        "fit",
        "excite",
        "control",
        "device-sim",
    }
    for name, module in COMMANDS.items():
        # One module per command, each with add_parser(subparsers) and run(args) -> int.
        assert module.__name__ == f"softmpc.cli.{name.replace('-', '_')}"
        assert callable(module.add_parser)
        assert callable(module.run)


def test_help_and_version_exit_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    assert "reproduce" in capsys.readouterr().out
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("softmpc 0.1.0")
