"""The tendon study in the registry: ``tendons``, run by ``softmpc reproduce --tendons``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from softmpc.errors import InvalidParameterError
from softmpc.studies.registry import STUDIES, Study, StudyContext, Switch
from softmpc.studies.run import check_scenario_fits
from softmpc.studies.tendons.report import tendon_document, tendon_figures, tendon_markdown
from softmpc.studies.tendons.runs import (
    FRICTIONS,
    TendonRuns,
    finger_tendons,
    run_tendon_study,
    tendon_controllers,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["TendonStudy"]


class TendonStudy(Study):
    """The ramp through the tendon finger's cables
    (:func:`~softmpc.studies.tendons.runs.run_tendon_study`) with every controller that
    drives tendons at μ = 0, 0.1, 0.3 (option ``tau``: the tensions' lag [s], 0 by
    default), and the hysteresis loops, as ``metrics.json``'s ``tendons`` key, a section of
    ``metrics.md`` and ``tendons_*.png``. The arm's own actuator is replaced by the
    finger's tendons. Not run by default (``softmpc reproduce --tendons``; with a 20 ms
    lag ``--tendons-lag``)."""

    name = "tendons"
    description = (
        "the tendon study (the ramp through four tendons at capstan friction 0, 0.1, 0.3 "
        "with every controller that drives them, and the hysteresis loops)"
    )
    tags: frozenset[str] = frozenset()
    options: Mapping[str, Any] = {"tau": 0.0}
    switches: Mapping[str, Switch] = {
        "tendons-lag": Switch(
            "run the tendon study with a 20 ms tension lag (the torque controllers through "
            "the least tensions do not know it; docs/actuation.md)",
            {"tau": 0.02},
        )
    }

    def check(self, context: StudyContext) -> None:
        """Refuse an arm the ramp or the tendons do not fit, or a negative lag."""
        check_scenario_fits("ramp", context.settings.arm)
        tau = context.options["tau"]
        if not isinstance(tau, int | float) or tau < 0.0:
            raise InvalidParameterError(f"the tendon study's tau must be >= 0 [s], got {tau!r}")
        from softmpc.model.arm import SoftArm

        arm = context.settings.arm
        SoftArm(arm.segments, gravity=arm.gravity, actuator=finger_tendons(0.0, float(tau)))

    def steps(self, options: Mapping[str, Any]) -> int:
        """One per controller and μ."""
        return len(tendon_controllers()[0]) * len(FRICTIONS)

    def run(self, context: StudyContext) -> TendonRuns:
        """:func:`~softmpc.studies.tendons.runs.run_tendon_study` with the shared settings."""
        return run_tendon_study(
            FRICTIONS,
            tau=float(context.options["tau"]),
            **context.settings.keywords(),
            runs=context.runs,
            progress=context.progress,
        )

    def document(self, result: TendonRuns) -> dict[str, Any]:
        """``{"tendons": tendon_document(result)}``."""
        return {"tendons": tendon_document(result)}

    def markdown(self, document: Mapping[str, Any]) -> str:
        """:func:`~softmpc.studies.tendons.report.tendon_markdown`."""
        return tendon_markdown(document["tendons"])

    def figures(self, result: TendonRuns) -> dict[str, Figure]:
        """:func:`~softmpc.studies.tendons.report.tendon_figures`."""
        return tendon_figures(result)


STUDIES.add(TendonStudy())
