"""Beyond the paper: every controller on the ramp under input limits, mismatch and a tip force.

``runs`` holds the cases, the controllers and :func:`run_comparison`; ``report`` the
comparison's ``extended`` key of ``metrics.json``, its Markdown and its figure; ``study``
registers it in :data:`softmpc.studies.STUDIES` as ``extended`` (docs/control.md, "Beyond
the paper").
"""

from softmpc.studies.extended.report import (
    COMPARISON_FIGURE,
    comparison_document,
    comparison_figure,
    comparison_markdown,
)
from softmpc.studies.extended.runs import (
    CASES,
    COMPARISON_CONTROLLERS,
    CONTACT,
    MISMATCH,
    TAU_LIMIT,
    Comparison,
    ComparisonCase,
    ContactForce,
    build_controller,
    case_limit,
    contact_force,
    run_comparison,
)
from softmpc.studies.extended.study import ExtendedStudy

__all__ = [
    "CASES",
    "COMPARISON_CONTROLLERS",
    "COMPARISON_FIGURE",
    "CONTACT",
    "MISMATCH",
    "TAU_LIMIT",
    "Comparison",
    "ComparisonCase",
    "ContactForce",
    "ExtendedStudy",
    "build_controller",
    "case_limit",
    "comparison_document",
    "comparison_figure",
    "comparison_markdown",
    "contact_force",
    "run_comparison",
]
