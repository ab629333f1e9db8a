"""The tendon study: the paper's ramp through the tendon finger's cables at several capstan
frictions with every controller that drives them, and the hysteresis loops
(``runs``: what it simulates; ``report``: document, Markdown, figures; ``study``: its
entry in the study registry)."""

from softmpc.studies.tendons.report import tendon_document, tendon_figures, tendon_markdown
from softmpc.studies.tendons.runs import (
    FRICTIONS,
    HysteresisLoop,
    TendonRuns,
    finger_tendons,
    run_hysteresis,
    run_tendon_study,
    tendon_controllers,
)
from softmpc.studies.tendons.study import TendonStudy

__all__ = [
    "FRICTIONS",
    "HysteresisLoop",
    "TendonRuns",
    "TendonStudy",
    "finger_tendons",
    "run_hysteresis",
    "run_tendon_study",
    "tendon_controllers",
    "tendon_document",
    "tendon_figures",
    "tendon_markdown",
]
