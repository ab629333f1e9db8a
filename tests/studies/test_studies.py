"""The study registry (softmpc.studies.registry), the timed run grid and the shared runs
(softmpc.studies.grid), and reproduce over the registry (softmpc.studies.reproduction):
a study is one folder and its registration, and reproduce writes what each study gives."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import softmpc.studies.grid
from softmpc import PAPER_ARM
from softmpc.errors import InvalidParameterError, SimulationDiverged
from softmpc.studies import (
    REPRODUCE,
    STUDIES,
    Study,
    StudyContext,
    StudyRegistry,
    StudySettings,
    chosen_studies,
    reproduce,
    step_count,
)
from softmpc.studies.grid import ScenarioRuns, nested, run_grid
from softmpc.studies.registry import Replay
from softmpc.studies.run import run_scenario

PNG = b"\x89PNG\r\n\x1a\n"
ROOT = Path(__file__).resolve().parents[2]


# ---- the registry --------------------------------------------------------------------------


def test_every_study_is_registered_in_its_order() -> None:
    """Registration order is run order: the NonlinearMPC study after the two whose runs it
    takes; the hybrid study (minutes) and the tendon study only when asked for."""
    assert STUDIES.names() == ("paper", "extended", "actuation", "nmpc", "hybrid", "tendons")
    assert STUDIES.names(REPRODUCE) == ("paper", "extended", "actuation", "nmpc")
    for name, study in STUDIES.items():
        assert study.name == name
        folder = ROOT / "softmpc" / "studies" / name.replace("-", "_")
        assert (folder / "study.py").is_file()  # one folder each
        assert study.description.startswith("the ")
        assert study.steps(STUDIES.options(name)) > 0


def test_the_registry_is_complete_whatever_is_imported_first() -> None:
    code = "from softmpc.studies.registry import STUDIES; print(list(STUDIES))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    ).stdout
    assert out.strip() == str(list(STUDIES))


class Toy(Study):
    """A study of one short PID run, writing what a study can write."""

    description = "the toy study"
    tags = frozenset({"toy"})
    options: Mapping[str, Any] = {"t_final": 0.01}

    def __init__(self, name: str, keys: tuple[str, ...] = ("toy",)) -> None:
        self.name, self.keys = name, keys
        self.checked: list[StudySettings] = []

    def check(self, context: StudyContext) -> None:
        self.checked.append(context.settings)
        t_final = context.options["t_final"]
        if t_final <= 0.0:
            raise InvalidParameterError(f"the toy's t_final must be > 0, got {t_final}")

    def steps(self, options: Mapping[str, Any]) -> int:
        return 1

    def run(self, context: StudyContext) -> Any:
        arm, t_final = context.settings.arm, context.options["t_final"]
        result = context.runs.run("ramp", "pid", arm=arm, t_final=t_final)
        context.progress(f"{self.name}/pid")
        return result

    def document(self, result: Any) -> dict[str, Any]:
        return {key: {"q_final": result.q[-1].tolist()} for key in self.keys}

    def markdown(self, document: Mapping[str, Any]) -> str:
        return f"## {self.name}\n\n{json.dumps(document)}\n"

    def figures(self, result: Any) -> dict[str, Any]:
        from softmpc.analysis.plots import curvature_figure

        return {f"{self.name}.png": curvature_figure({"pid": result}, 1)}

    def saved_runs(self, result: Any) -> dict[str, Any]:
        return {f"runs/{self.name}.npz": result}

    def replays(self, result: Any, options: Mapping[str, Any]) -> list[Replay]:
        return [Replay(f"{self.name}.html", result, PAPER_ARM, f"the {self.name} run")]


@pytest.fixture
def registry(monkeypatch: pytest.MonkeyPatch) -> StudyRegistry:
    """STUDIES with two toy studies added for the test."""
    monkeypatch.setattr(STUDIES, "_entries", dict(STUDIES.items()))
    STUDIES.add(Toy("toy"))
    STUDIES.add(Toy("toy-too", keys=("toy-too",)))
    return STUDIES


def test_adding_a_study_is_its_registration(registry: StudyRegistry, tmp_path: Path) -> None:
    """A registered study runs through reproduce: its figure, saved run, replay, metrics.json
    keys and metrics.md section, and the progress steps step_count promised."""
    labels: list[str] = []
    report = reproduce(tmp_path / "out", studies=["toy-too", "toy"], progress=labels.append)
    out = report.out
    assert labels == [
        "toy/pid",
        "toy-too/pid",
        "toy outputs",
        "toy-too outputs",
        "metrics",
        "replays",
    ]
    assert len(labels) == step_count(["toy", "toy-too"])
    written = sorted(str(p.relative_to(out)) for p in report.files)
    assert written == sorted(
        [
            "toy.png",
            "toy-too.png",
            "runs/toy.npz",
            "runs/toy-too.npz",
            "toy.html",
            "toy-too.html",
            "metrics.json",
            "metrics.md",
        ]
    )
    assert (out / "toy.png").read_bytes()[:8] == PNG
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert list(doc) == ["toy", "toy-too"]  # registration order, not the order asked
    assert doc["toy"] == doc["toy-too"]  # the same run, made once and shared
    md = (out / "metrics.md").read_text(encoding="utf-8")
    assert md == registry["toy"].markdown({"toy": doc["toy"]}) + "\n" + registry[
        "toy-too"
    ].markdown({"toy-too": doc["toy-too"]})
    assert report.notes == [
        "the HTML replays show the toy run, the toy-too run (open them in a browser; no "
        "server needed)"
    ]


def test_two_studies_cannot_claim_one_key(registry: StudyRegistry, tmp_path: Path) -> None:
    registry.add(Toy("toy-clash", keys=("toy",)))
    with pytest.raises(RuntimeError, match="the toy-clash and toy studies both write the "):
        reproduce(tmp_path / "out", studies=["toy", "toy-clash"], replays=False)
    assert not (tmp_path / "out").exists()


def test_options_are_checked_before_anything_runs(registry: StudyRegistry, tmp_path: Path) -> None:
    toy = registry["toy"]
    assert isinstance(toy, Toy)
    with pytest.raises(InvalidParameterError, match=r"the toy study's options are \['t_final'\]"):
        reproduce(tmp_path / "out", studies=["toy"], options={"toy": {"tfinal": 1.0}})
    with pytest.raises(InvalidParameterError, match="the toy's t_final must be > 0, got -1"):
        reproduce(tmp_path / "out", studies=["toy"], options={"toy": {"t_final": -1}})
    assert toy.checked[-1].arm is PAPER_ARM
    with pytest.raises(InvalidParameterError, match=r"options given for studies that do not"):
        chosen_studies(["toy"], {"nmpc": {}})
    assert chosen_studies(["toy-too", "toy"], {"toy": {"t_final": 0.5}}) == {
        "toy": {"t_final": 0.5},
        "toy-too": {"t_final": 0.01},
    }
    assert not (tmp_path / "out").exists()


def test_unknown_and_misnamed_studies() -> None:
    with pytest.raises(
        InvalidParameterError,
        match=r"study must be one of \['paper', .*got 'nmcp'; did you mean 'nmpc'\?",
    ):
        STUDIES["nmcp"]
    with pytest.raises(InvalidParameterError, match="reproduce needs at least one study"):
        chosen_studies([])
    fresh = StudyRegistry()
    fresh.add(Toy("toy"))
    with pytest.raises(RuntimeError, match="study 'toy' is registered twice"):
        fresh.add(Toy("toy"))
    with pytest.raises(RuntimeError, match="lowercase-hyphenated, got 'Toy_Study'"):
        fresh.add(Toy("Toy_Study"))
    assert fresh.names("toy") == ("toy",)
    assert fresh.names(REPRODUCE) == ()


# ---- the grid --------------------------------------------------------------------------------


def test_the_grid_times_each_cell_and_reports_it() -> None:
    labels: list[str] = []
    grid = run_grid(
        [("a", 1), ("a", 2), ("b", 1)],
        lambda name, k: f"{name}{k}",
        label="{}/{}".format,
        progress=labels.append,
        known=lambda name, k: "earlier" if name == "b" else None,
    )
    assert labels == ["a/1", "a/2", "b/1"]
    assert grid.values_nested() == {"a": {1: "a1", 2: "a2"}, "b": {1: "earlier"}}
    assert grid.values_nested(dicts=1) == {"a": ["a1", "a2"], "b": ["earlier"]}
    times = grid.wall_times_nested()
    assert times["b"][1] is None  # not run here
    assert all(t >= 0.0 for t in times["a"].values())
    with pytest.raises(InvalidParameterError, match=r"must differ, got twice: \["):
        run_grid([("a",), ("a",)], lambda name: pytest.fail("ran"), label=str)


def test_nested() -> None:
    cells = {("r", "x", 0): 1, ("r", "x", 1): 2, ("r", "y", 0): 3, ("s", "x", 0): 4}
    assert nested(cells) == {"r": {"x": {0: 1, 1: 2}, "y": {0: 3}}, "s": {"x": {0: 4}}}
    assert nested(cells, dicts=2) == {"r": {"x": [1, 2], "y": [3]}, "s": {"x": [4]}}
    assert nested(cells, dicts=0) == [[[1, 2], [3]], [[4]]]
    assert nested({}) == {}


def test_shared_runs_are_made_once_by_their_arguments(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[str, str]] = []

    def counted(scenario: str, controller: str, **settings: Any) -> Any:
        calls.append((scenario, controller))
        return run_scenario(scenario, controller, **settings)

    monkeypatch.setattr(softmpc.studies.grid, "run_scenario", counted)
    runs = ScenarioRuns()
    first = runs.run("ramp", "pid", t_final=0.01)
    # The same arguments, defaults written out or not: the same run.
    assert runs.run("ramp", "pid", t_final=0.01, arm=PAPER_ARM, physics_dt=None) is first
    assert runs.known("ramp", "pid", t_final=0.01, control_dt=1e-3) is first
    assert runs.known("ramp", "pid", t_final=0.02) is None
    heavier = PAPER_ARM.scaled(mass=1.2)
    assert runs.run("ramp", "pid", t_final=0.01, arm=heavier) is not first
    limited = runs.run("ramp", "pid", t_final=0.01, tau_min=[-0.1, -0.1], tau_max=0.1)
    assert (
        runs.run("ramp", "pid", t_final=0.01, tau_min=np.array([-0.1, -0.1]), tau_max=0.1)
        is limited
    )
    assert calls == [("ramp", "pid")] * 3
    assert len(runs) == 3


def test_a_failed_run_is_not_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    outcomes = [SimulationDiverged("diverged"), None]

    def flaky(scenario: str, controller: str, **settings: Any) -> Any:
        outcome = outcomes.pop(0)
        if outcome is not None:
            raise outcome
        return run_scenario(scenario, controller, **settings)

    monkeypatch.setattr(softmpc.studies.grid, "run_scenario", flaky)
    runs = ScenarioRuns()
    with pytest.raises(SimulationDiverged, match="diverged"):
        runs.run("ramp", "pid", t_final=0.01)
    assert runs.known("ramp", "pid", t_final=0.01) is None
    assert runs.run("ramp", "pid", t_final=0.01).t[-1] == pytest.approx(0.01)


def test_the_nonlinear_mpc_study_takes_the_runs_others_made() -> None:
    """The paper's MPC ramp made earlier is the NonlinearMPC study's (its wall time None);
    the same run made anew would be identical, which is why it is not."""
    from softmpc.studies.nmpc import run_nmpc_study
    from softmpc.studies.paper import run_paper

    runs = ScenarioRuns()
    paper = run_paper(t_final=0.01, runs=runs)
    made = len(runs)
    nmpc = run_nmpc_study(t_final=0.01, grasp_time=0.01, runs=runs)
    assert nmpc.runs["ramp"]["mpc"] is paper.runs["ramp"]["mpc"]
    assert nmpc.wall_time["ramp"]["mpc"] is None
    assert nmpc.wall_time["ramp"]["nonlinear-mpc"] > 0.0
    assert len(runs) == made + 1 + 3  # its NonlinearMPC ramp and the three lag runs
    again = run_scenario("ramp", "mpc", t_final=0.01, integrator="dp5")
    np.testing.assert_array_equal(again.q, paper.runs["ramp"]["mpc"].q)


# ---- the hybrid study, through reproduce -----------------------------------------------------


def test_the_hybrid_study_checks_its_meshes_before_running(tmp_path: Path) -> None:
    with pytest.raises(InvalidParameterError, match=r"meshes must be one of \['visual', 'coll"):
        reproduce(tmp_path / "out", studies=["hybrid"], options={"hybrid": {"meshes": "fancy"}})
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_hybrid_study_runs_when_asked(tmp_path: Path) -> None:
    report = reproduce(tmp_path / "out", t_final=0.02, studies=["hybrid"], replays=False)
    names = sorted(p.name for p in report.files)
    assert names == [
        "hybrid_carry_error.png",
        "hybrid_carry_rms.png",
        "hybrid_reach.png",
        "metrics.json",
        "metrics.md",
    ]
    hybrid = report.metrics["hybrid"]
    assert list(report.metrics) == ["hybrid"]
    assert set(hybrid["carry"]) == {"mpc", "computed-torque", "pid"}
    assert hybrid["settings"]["reach_t_final_s"] == 0.02  # t_final when shorter than 2 s
    assert hybrid["wall_time_s"]["carry"]["pid"]["moving"] > 0.0
    assert report.markdown.startswith("## A Panda carrying the finger")
    assert "| PID |" in report.markdown
