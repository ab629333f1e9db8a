"""The hybrid scenarios' runs, figures, metrics and replays (``softmpc hybrid`` and docs/hybrid.md).

:func:`run_study` runs the carry scenario (:func:`~softmpc.studies.hybrid.run_carry`) for
each finger controller with the hand moving and holding, and the reach scenario
(:func:`~softmpc.studies.hybrid.run_reach`); :func:`write_study` saves its figures,
``metrics.json`` and the replays of the moving carry and of the reach.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from softmpc._atomic import staged_directory
from softmpc.analysis.plots import save_figure
from softmpc.controllers import CONTROLLERS
from softmpc.errors import InvalidParameterError
from softmpc.model.hybrid import HybridRobot
from softmpc.sim.result import SimulationResult
from softmpc.studies.hybrid import (
    HAND_PATH,
    carry_metrics,
    panda_finger,
    reach_metrics,
    run_carry,
    run_reach,
)
from softmpc.studies.run import json_ready

__all__ = [
    "FINGER_CONTROLLERS",
    "HybridStudy",
    "carry_error_figure",
    "carry_rms_figure",
    "reach_figure",
    "run_study",
    "write_study",
]

FINGER_CONTROLLERS = ("mpc", "computed-torque", "pid")
"""The finger's controllers compared: the paper's MPC and PID, and computed torque."""

_COLORS = {"mpc": "tab:blue", "pid": "tab:red", "computed-torque": "tab:green"}


@dataclass
class HybridStudy:
    """The runs of the hybrid scenarios.

    Attributes:
        robot: the robot.
        carry: finger controller -> {"moving": run, "holding": run}.
        reach: the reach run.
        target: the reach's target in the world frame [m], shape (3,).
        goal: the reach's goal configuration, shape (n,).
        settings: what was run (t_final, the hand's path, ...).
    """

    robot: HybridRobot
    carry: dict[str, dict[str, SimulationResult]]
    reach: SimulationResult
    target: np.ndarray
    goal: np.ndarray
    settings: dict[str, Any]

    def metrics(self) -> dict[str, Any]:
        """Every run's metrics, JSON-ready."""
        carry = {
            name: {mode: carry_metrics(run) for mode, run in runs.items()}
            for name, runs in self.carry.items()
        }
        out = {
            "settings": self.settings,
            "carry": carry,
            "reach": reach_metrics(self.reach, self.target),
        }
        plain: dict[str, Any] = json_ready(out)
        return plain


def run_study(
    controllers: Sequence[str] = FINGER_CONTROLLERS,
    *,
    t_final: float = 3.0,
    reach_t_final: float = 2.0,
    displacement: Sequence[float] = HAND_PATH,
    robot: HybridRobot | None = None,
) -> HybridStudy:
    """Run the carry scenario for each finger controller (moving, holding) and the reach.

    Raises:
        InvalidParameterError: an unknown controller name.
    """
    for name in controllers:
        CONTROLLERS[name]  # an unknown name fails before any run
    the_robot = panda_finger() if robot is None else robot
    carry = {
        name: {
            mode: run_carry(
                name,
                moving=mode == "moving",
                robot=the_robot,
                t_final=t_final,
                displacement=displacement,
            )
            for mode in ("moving", "holding")
        }
        for name in controllers
    }
    reach, target, goal = run_reach(robot=the_robot, t_final=reach_t_final)
    settings = {
        "robot": repr(the_robot),
        "t_final_s": t_final,
        "reach_t_final_s": reach_t_final,
        "hand_path_m": list(displacement),
        "controllers": list(controllers),
    }
    return HybridStudy(the_robot, carry, reach, target, goal, settings)


def _figure(rows: int, height: float) -> tuple[Figure, list[Any]]:
    fig = Figure(figsize=(7.0, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]


def _label(name: str) -> str:
    return CONTROLLERS[name].label if name in CONTROLLERS else name


def carry_error_figure(study: HybridStudy) -> Figure:
    """The finger's curvature error per segment over time, hand moving (solid) and holding."""
    n = study.robot.arms[0].n_segments
    fig, axes = _figure(n, 2.2 * n + 0.8)
    for name, runs in study.carry.items():
        for mode, style in (("moving", "-"), ("holding", ":")):
            finger = runs[mode].soft()
            for i, ax in enumerate(axes):
                ax.plot(
                    finger.t,
                    np.degrees(finger.q[:, i] - finger.q_ref[:, i]),
                    style,
                    color=_COLORS.get(name),
                    label=f"{_label(name)}, hand {mode}",
                )
    first = next(iter(study.carry.values()))["moving"]
    start, end = 0.5, 1.5
    for i, ax in enumerate(axes):
        ax.axvspan(start, end, color="0.9", zorder=0)
        ax.set_ylabel(f"segment {i + 1} error [deg]")
        ax.grid(True, alpha=0.3)
        ax.set_xlim(first.t[0], first.t[-1])
    axes[-1].set_xlabel("t [s] (shaded: the hand moves 0.3 m)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title("Finger curvature error on the Panda: hand moving vs holding")
    return fig


def carry_rms_figure(study: HybridStudy) -> Figure:
    """The finger's curvature RMS error per controller, hand moving and holding."""
    fig, (ax,) = _figure(1, 3.2)
    names = list(study.carry)
    x = np.arange(len(names))
    for k, mode in enumerate(("holding", "moving")):
        values = [carry_metrics(study.carry[n][mode])["finger_curvature_rms_rad"] for n in names]
        bars = ax.bar(x + (k - 0.5) * 0.38, np.degrees(values), 0.38, label=f"hand {mode}")
        ax.bar_label(bars, fmt="%.3g", fontsize=7)
    ax.set_xticks(x, [_label(n) for n in names])
    ax.set_ylabel("curvature RMS error [deg]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("Finger's ramp on the Panda: the arm's motion as a disturbance")
    return fig


def reach_figure(study: HybridStudy) -> Figure:
    """The reach: the world tip's distance to the target, and the finger's bending angles."""
    run = study.reach
    if run.tip_world is None:
        raise InvalidParameterError("reach_figure needs a robot's run (tip_world), got None")
    fig, (top, bottom) = _figure(2, 5.0)
    distance = np.linalg.norm(run.tip_world - study.target, axis=1)
    top.semilogy(run.t, np.maximum(distance, 1e-6) * 1e3, color="tab:blue")
    top.axhline(5.0, color="0.5", linestyle=":", label="5 mm")
    top.set_ylabel("tip to target [mm]")
    top.legend(fontsize=8)
    top.grid(True, alpha=0.3)
    top.set_title("Reaching a world point with the arm and the finger")
    finger = run.soft()
    for i in range(finger.n):
        line = bottom.plot(finger.t, np.degrees(finger.q[:, i]), label=f"segment {i + 1}")
        bottom.plot(finger.t, np.degrees(finger.q_ref[:, i]), "--", color=line[0].get_color())
    bottom.set_ylabel("finger bending [deg]")
    bottom.set_xlabel("t [s]")
    bottom.legend(fontsize=8)
    bottom.grid(True, alpha=0.3)
    return fig


def write_study(
    study: HybridStudy,
    out: str | PathLike[str],
    *,
    replays: bool = True,
    meshes: str = "visual",
    force: bool = False,
) -> list[Path]:
    """Write the study's figures, ``metrics.json`` and (optionally) replays into ``out``.

    Returns:
        The files written.
    """
    from softmpc.viz.replay import write_replay

    dest = Path(out)
    figures = {
        "hybrid_carry_error.png": carry_error_figure(study),
        "hybrid_carry_rms.png": carry_rms_figure(study),
        "hybrid_reach.png": reach_figure(study),
    }
    names = []
    with staged_directory(dest, force=force) as tmp:
        for fname, fig in figures.items():
            save_figure(fig, tmp / fname)
            names.append(fname)
        (tmp / "metrics.json").write_text(json.dumps(study.metrics(), indent=2) + "\n")
        names.append("metrics.json")
        if replays:
            first = next(iter(study.carry))
            write_replay(
                study.carry[first]["moving"], study.robot, tmp / "carry.html", meshes=meshes
            )
            write_replay(study.reach, study.robot, tmp / "reach.html", meshes=meshes)
            names += ["carry.html", "reach.html"]
    return [dest / n for n in names]
