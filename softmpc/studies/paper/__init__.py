"""The paper's simulation study (Sec. IV): both scenarios with both of its controllers.

``runs`` holds the paper's settings, the numbers it reports and :func:`run_paper`;
``report`` the study's part of ``metrics.json``, its Markdown and the reproductions of
Figs. 4-11; ``study`` registers it in :data:`softmpc.studies.STUDIES` as ``paper``, the
first part of ``softmpc reproduce``.
"""

from softmpc.studies.paper.report import (
    TORQUE_INPUT,
    paper_document,
    paper_figure_files,
    paper_markdown,
)
from softmpc.studies.paper.runs import (
    CONTROL_DT,
    PAPER_INTEGRATOR,
    PAPER_REPORTED,
    PAPER_SCENARIOS,
    PAPER_TARGET_Q,
    REPLAY_CONTROLLER,
    T_FINAL,
    PaperRuns,
    paper_controllers,
    run_paper,
)
from softmpc.studies.paper.study import PaperStudy

__all__ = [
    "CONTROL_DT",
    "PAPER_INTEGRATOR",
    "PAPER_REPORTED",
    "PAPER_SCENARIOS",
    "PAPER_TARGET_Q",
    "REPLAY_CONTROLLER",
    "TORQUE_INPUT",
    "T_FINAL",
    "PaperRuns",
    "PaperStudy",
    "paper_controllers",
    "paper_document",
    "paper_figure_files",
    "paper_markdown",
    "run_paper",
]
