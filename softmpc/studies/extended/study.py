"""The extended comparison in the registry: ``extended``, run by ``softmpc reproduce``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from softmpc.controllers.registry import require_torque_input
from softmpc.studies.extended.report import (
    COMPARISON_FIGURE,
    comparison_document,
    comparison_figure,
    comparison_markdown,
)
from softmpc.studies.extended.runs import (
    CASES,
    COMPARISON_CONTROLLERS,
    Comparison,
    run_comparison,
)
from softmpc.studies.registry import REPRODUCE, STUDIES, Study, StudyContext
from softmpc.studies.run import check_scenario_fits

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ExtendedStudy"]


class ExtendedStudy(Study):
    """Beyond the paper (:func:`~softmpc.studies.extended.runs.run_comparison`): every case
    of :data:`~softmpc.studies.extended.runs.CASES` with every controller of
    :data:`~softmpc.studies.extended.runs.COMPARISON_CONTROLLERS`, as ``metrics.json``'s
    ``extended`` key, a section of ``metrics.md`` and ``extended_comparison.png``."""

    name = "extended"
    description = (
        "the extended comparison beyond the paper (five controllers on the ramp under input "
        f"limits, model mismatch and a tip force: {len(CASES) * len(COMPARISON_CONTROLLERS)} "
        "runs)"
    )
    tags = frozenset({REPRODUCE})

    def check(self, context: StudyContext) -> None:
        """Refuse an arm with an actuator, or one the paper's ramp does not fit."""
        arm = context.settings.arm
        require_torque_input(arm, needed_by="softmpc reproduce's extended comparison")
        check_scenario_fits("ramp", arm)

    def steps(self, options: Mapping[str, Any]) -> int:
        """One per run: every case with every controller."""
        return len(CASES) * len(COMPARISON_CONTROLLERS)

    def run(self, context: StudyContext) -> Comparison:
        """:func:`~softmpc.studies.extended.runs.run_comparison` with the shared settings."""
        return run_comparison(**context.settings.keywords(), progress=context.progress)

    def document(self, result: Comparison) -> dict[str, Any]:
        """``{"extended": comparison_document(result)}``."""
        return {"extended": comparison_document(result)}

    def markdown(self, document: Mapping[str, Any]) -> str:
        """:func:`~softmpc.studies.extended.report.comparison_markdown`."""
        return comparison_markdown(document["extended"])

    def figures(self, result: Comparison) -> dict[str, Figure]:
        """:data:`~softmpc.studies.extended.report.COMPARISON_FIGURE`."""
        return {COMPARISON_FIGURE: comparison_figure(result)}


STUDIES.add(ExtendedStudy())
