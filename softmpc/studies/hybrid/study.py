"""The hybrid study in the registry: ``hybrid``, run by ``softmpc reproduce --hybrid`` only."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from softmpc.errors import InvalidParameterError
from softmpc.studies.hybrid.report import hybrid_document, hybrid_figures, hybrid_markdown
from softmpc.studies.hybrid.runs import (
    FINGER_CONTROLLERS,
    REACH_T_FINAL,
    HybridRuns,
    run_hybrid_study,
)
from softmpc.studies.registry import STUDIES, Replay, Study, StudyContext

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["MESHES", "ROBOT", "HybridStudy"]

ROBOT = "robot"
"""The tag of the studies that put the arm on a rigid robot (they need example-robot-data)."""

MESHES = ("visual", "collision")
"""The robot's meshes the replays can draw (:func:`softmpc.viz.replay.write_replay`)."""


class HybridStudy(Study):
    """A Panda carrying the finger (:func:`~softmpc.studies.hybrid.runs.run_hybrid_study`),
    as ``metrics.json``'s ``hybrid`` key, a section of ``metrics.md``, ``hybrid_*.png`` and
    the replays ``hybrid_carry.html`` and ``hybrid_reach.html`` (option ``meshes``:
    ``visual`` or ``collision``, the robot's meshes in them).

    It is not tagged :data:`~softmpc.studies.registry.REPRODUCE`: its runs take minutes
    (the stiff finger's substeps on a 9-joint robot), so ``softmpc reproduce`` runs it when
    asked (``--hybrid``). Carry runs last ``t_final``, the reach 2 s or ``t_final`` when
    shorter; the plant integrator is :func:`softmpc.simulate`'s default."""

    name = "hybrid"
    description = (
        "the hybrid study (a Panda carrying the finger: the hand moving 0.3 m while the "
        "finger ramps, and a reach with both; several minutes; docs/hybrid.md)"
    )
    tags = frozenset({ROBOT})
    options: Mapping[str, Any] = {"meshes": "visual"}

    def check(self, context: StudyContext) -> None:
        """Refuse meshes other than ``visual`` and ``collision``."""
        meshes = context.options["meshes"]
        if meshes not in MESHES:
            raise InvalidParameterError(
                f"the hybrid study's meshes must be one of {list(MESHES)}, got {meshes!r}"
            )

    def steps(self, options: Mapping[str, Any]) -> int:
        """One per run: each finger controller moving and holding, and the reach."""
        return 2 * len(FINGER_CONTROLLERS) + 1

    def run(self, context: StudyContext) -> HybridRuns:
        """:func:`~softmpc.studies.hybrid.runs.run_hybrid_study` with the shared arm, times
        and control period (its integrator is :func:`softmpc.simulate`'s default)."""
        settings = context.settings
        return run_hybrid_study(
            arm=settings.arm,
            t_final=settings.t_final,
            reach_t_final=min(REACH_T_FINAL, settings.t_final),
            control_dt=settings.control_dt,
            progress=context.progress,
        )

    def document(self, result: HybridRuns) -> dict[str, Any]:
        """``{"hybrid": hybrid_document(result)}``."""
        return {"hybrid": hybrid_document(result)}

    def markdown(self, document: Mapping[str, Any]) -> str:
        """:func:`~softmpc.studies.hybrid.report.hybrid_markdown`."""
        return hybrid_markdown(document["hybrid"])

    def figures(self, result: HybridRuns) -> dict[str, Figure]:
        """:func:`~softmpc.studies.hybrid.report.hybrid_figures`."""
        return hybrid_figures(result)

    def replays(self, result: HybridRuns, options: Mapping[str, Any]) -> list[Replay]:
        """The first controller's carry with the hand moving, and the reach, with the
        robot's ``meshes``."""
        first = next(iter(result.carry))
        meshes = {"meshes": options["meshes"]}
        carry = result.carry[first]["moving"]
        return [
            Replay("hybrid_carry.html", carry, result.robot, "the Panda's carry", meshes),
            Replay("hybrid_reach.html", result.reach, result.robot, "its reach", meshes),
        ]


STUDIES.add(HybridStudy())
