"""The NonlinearMPC study in the registry: ``nmpc``, run by ``softmpc reproduce``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from softmpc.controllers.registry import require_torque_input
from softmpc.studies.nmpc.report import nmpc_document, nmpc_figures, nmpc_markdown
from softmpc.studies.nmpc.runs import GRASP_TIME, NMPC_RUNS, NmpcRuns, run_nmpc_study
from softmpc.studies.registry import REPRODUCE, STUDIES, Study, StudyContext
from softmpc.studies.run import check_scenario_fits

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["NmpcStudy"]


class NmpcStudy(Study):
    """NonlinearMPC against the paper's MPC (:func:`~softmpc.studies.nmpc.runs.run_nmpc_study`),
    as ``metrics.json``'s ``nmpc`` key, a section of ``metrics.md`` and ``nmpc_*.png``.

    It runs after the paper and actuation studies: their runs of the ramp with the paper's
    MPC and through chambers lagging 20 ms, made with the same settings, are not repeated
    (the plant step is the integrator's default, so not when ``physics_dt`` is given)."""

    name = "nmpc"
    description = (
        "the NonlinearMPC study (the ramp, a grasp around an obstacle and the ramp through "
        "lagging chambers, against the paper's MPC)"
    )
    tags = frozenset({REPRODUCE})

    def check(self, context: StudyContext) -> None:
        """Refuse an arm with an actuator, or one the paper's ramp does not fit."""
        arm = context.settings.arm
        require_torque_input(arm, needed_by="softmpc reproduce's NonlinearMPC study")
        check_scenario_fits("ramp", arm)

    def steps(self, options: Mapping[str, Any]) -> int:
        """One per run, those taken from the other studies included."""
        return NMPC_RUNS

    def run(self, context: StudyContext) -> NmpcRuns:
        """:func:`~softmpc.studies.nmpc.runs.run_nmpc_study` with the shared settings but
        the plant step (the integrator's default); the grasp lasts 1 s, or ``t_final`` when
        shorter."""
        settings = context.settings
        return run_nmpc_study(
            arm=settings.arm,
            t_final=settings.t_final,
            grasp_time=min(GRASP_TIME, settings.t_final),
            control_dt=settings.control_dt,
            integrator=settings.integrator,
            runs=context.runs,
            progress=context.progress,
        )

    def document(self, result: NmpcRuns) -> dict[str, Any]:
        """``{"nmpc": nmpc_document(result)}``."""
        return {"nmpc": nmpc_document(result)}

    def markdown(self, document: Mapping[str, Any]) -> str:
        """:func:`~softmpc.studies.nmpc.report.nmpc_markdown`."""
        return nmpc_markdown(document["nmpc"])

    def figures(self, result: NmpcRuns) -> dict[str, Figure]:
        """:func:`~softmpc.studies.nmpc.report.nmpc_figures`."""
        return nmpc_figures(result)


STUDIES.add(NmpcStudy())
