"""The paper study in the registry: the paper's Sec. IV, the first part of ``softmpc reproduce``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from softmpc.controllers import CONTROLLERS
from softmpc.controllers.registry import require_torque_input
from softmpc.studies.paper.report import paper_document, paper_figure_files, paper_markdown
from softmpc.studies.paper.runs import (
    PAPER_SCENARIOS,
    REPLAY_CONTROLLER,
    PaperRuns,
    paper_controllers,
    run_paper,
)
from softmpc.studies.registry import REPRODUCE, STUDIES, Replay, Study, StudyContext
from softmpc.studies.run import check_scenario_fits

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from softmpc.sim.result import SimulationResult

__all__ = ["PaperStudy"]


class PaperStudy(Study):
    """The paper's Sec. IV (:func:`~softmpc.studies.paper.runs.run_paper`): Figs. 4-11,
    ``metrics.json``'s settings, paper and scenarios, the table that opens ``metrics.md``,
    the runs as ``runs/<scenario>_<controller>.npz`` and the MPC runs' replays."""

    name = "paper"
    description = (
        "the paper's Sec. IV (the ramp, eq. (50), and the sine, eq. (52), with its MPC and "
        "PID; Figs. 4-11 and the table beside the paper's numbers)"
    )
    tags = frozenset({REPRODUCE})

    def check(self, context: StudyContext) -> None:
        """Refuse an arm with an actuator (the paper's inputs are torques) or one the
        paper's references do not fit."""
        arm = context.settings.arm
        require_torque_input(arm, needed_by="softmpc reproduce's paper study")
        for scenario in PAPER_SCENARIOS:
            check_scenario_fits(scenario, arm)

    def steps(self, options: Mapping[str, Any]) -> int:
        """One per run: every scenario with every controller."""
        return len(PAPER_SCENARIOS) * len(paper_controllers())

    def run(self, context: StudyContext) -> PaperRuns:
        """:func:`~softmpc.studies.paper.runs.run_paper` with the shared settings."""
        return run_paper(
            **context.settings.keywords(), runs=context.runs, progress=context.progress
        )

    def document(self, result: PaperRuns) -> dict[str, Any]:
        """:func:`~softmpc.studies.paper.report.paper_document`."""
        return paper_document(result)

    def markdown(self, document: Mapping[str, Any]) -> str:
        """:func:`~softmpc.studies.paper.report.paper_markdown`."""
        return paper_markdown(document)

    def figures(self, result: PaperRuns) -> dict[str, Figure]:
        """:func:`~softmpc.studies.paper.report.paper_figure_files`."""
        return paper_figure_files(result)

    def saved_runs(self, result: PaperRuns) -> dict[str, SimulationResult]:
        """Every run as ``runs/<scenario>_<controller>.npz``."""
        return {
            f"runs/{scenario}_{ctrl}.npz": res
            for scenario, by_controller in result.runs.items()
            for ctrl, res in by_controller.items()
        }

    def replays(self, result: PaperRuns, options: Mapping[str, Any]) -> list[Replay]:
        """The :data:`REPLAY_CONTROLLER` run of each scenario, ``replay_<scenario>_mpc.html``."""
        shows = f"the {CONTROLLERS[REPLAY_CONTROLLER].label} runs"
        return [
            Replay(
                f"replay_{scenario}_{REPLAY_CONTROLLER}.html",
                by_controller[REPLAY_CONTROLLER],
                result.arm,
                shows,
            )
            for scenario, by_controller in result.runs.items()
        ]


STUDIES.add(PaperStudy())
