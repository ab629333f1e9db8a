"""The actuation study in the registry: ``actuation``, run by ``softmpc reproduce``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from softmpc.errors import InvalidParameterError
from softmpc.studies.actuation.report import (
    actuation_document,
    actuation_figures,
    actuation_markdown,
)
from softmpc.studies.actuation.runs import (
    PRESETS,
    ActuationRuns,
    preset_runs,
    run_actuation_study,
)
from softmpc.studies.registry import REPRODUCE, STUDIES, Study, StudyContext, Switch
from softmpc.studies.run import check_scenario_fits

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ActuationStudy"]


class ActuationStudy(Study):
    """The pressure-actuation study
    (:func:`~softmpc.studies.actuation.runs.run_actuation_study`) in one of its
    :data:`~softmpc.studies.actuation.runs.PRESETS` (option ``preset``: ``quick`` by
    default, ``full`` with ``softmpc reproduce --full-actuation``), as ``metrics.json``'s
    ``actuation`` key, a section of ``metrics.md`` and ``actuation_*.png``. The arm's own
    actuator, if any, is replaced by the finger's chambers and valves."""

    name = "actuation"
    description = (
        "the pressure-actuation study (its quick preset: the ramp through chambers lagging "
        "0, 20, 50 ms with every controller, and one valve)"
    )
    tags = frozenset({REPRODUCE})
    options: Mapping[str, Any] = {"preset": "quick"}
    switches: Mapping[str, Switch] = {
        "full-actuation": Switch(
            "run the full pressure-actuation study (both scenarios, lags 0-50 ms, 9 valves; "
            "several minutes; docs/actuation.md)",
            {"preset": "full"},
        )
    }

    def check(self, context: StudyContext) -> None:
        """Refuse an unknown preset, or an arm the preset's scenarios do not fit."""
        preset = context.options["preset"]
        if preset not in PRESETS:
            raise InvalidParameterError(
                f"the actuation study's preset must be one of {sorted(PRESETS)}, got {preset!r}"
            )
        for scenario in PRESETS[preset]["scenarios"]:
            check_scenario_fits(scenario, context.settings.arm)

    def steps(self, options: Mapping[str, Any]) -> int:
        """One per run of the preset (:func:`~softmpc.studies.actuation.runs.preset_runs`)."""
        return preset_runs(options["preset"])

    def run(self, context: StudyContext) -> ActuationRuns:
        """:func:`~softmpc.studies.actuation.runs.run_actuation_study` in the preset, with
        the shared settings."""
        return run_actuation_study(
            context.options["preset"],
            **context.settings.keywords(),
            runs=context.runs,
            progress=context.progress,
        )

    def document(self, result: ActuationRuns) -> dict[str, Any]:
        """``{"actuation": actuation_document(result)}``."""
        return {"actuation": actuation_document(result)}

    def markdown(self, document: Mapping[str, Any]) -> str:
        """:func:`~softmpc.studies.actuation.report.actuation_markdown`."""
        return actuation_markdown(document["actuation"])

    def figures(self, result: ActuationRuns) -> dict[str, Figure]:
        """:func:`~softmpc.studies.actuation.report.actuation_figures`."""
        return actuation_figures(result)


STUDIES.add(ActuationStudy())
