"""The hybrid study's runs: the carry scenario per finger controller, moving and holding, and
the reach (docs/hybrid.md).

:func:`run_hybrid_study` runs the carry scenario (:func:`~softmpc.studies.hybrid.scenarios.
run_carry`) for each finger controller with the hand moving and holding, and the reach
scenario (:func:`~softmpc.studies.hybrid.scenarios.run_reach`), on one Panda carrying the
arm (:func:`~softmpc.studies.hybrid.scenarios.panda_finger`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import product
from typing import Any

import numpy as np

from softmpc.controllers import CONTROLLERS
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.hybrid import HybridRobot
from softmpc.sim.result import SimulationResult
from softmpc.studies.grid import run_grid
from softmpc.studies.hybrid.scenarios import (
    HAND_PATH,
    carry_metrics,
    panda_finger,
    reach_metrics,
    run_carry,
    run_reach,
)
from softmpc.studies.registry import Progress
from softmpc.studies.run import json_ready

__all__ = ["CARRY_MODES", "FINGER_CONTROLLERS", "REACH_T_FINAL", "HybridRuns", "run_hybrid_study"]

FINGER_CONTROLLERS = ("mpc", "computed-torque", "pid")
"""The finger's controllers compared: the paper's MPC and PID, and computed torque."""

CARRY_MODES = ("moving", "holding")
"""The carry scenario with the hand moving along its path, and held at the start."""

REACH_T_FINAL = 2.0
"""Simulated time of the reach [s]."""


@dataclass
class HybridRuns:
    """The runs of the hybrid scenarios.

    Attributes:
        robot: the robot.
        carry: finger controller -> {"moving": run, "holding": run}.
        reach: the reach run.
        target: the reach's target in the world frame [m], shape (3,).
        goal: the reach's goal configuration, shape (n,).
        settings: what was run (t_final, the hand's path, ...).
        wall_time: ``carry`` -> controller -> mode -> wall time [s], and ``reach`` [s].
    """

    robot: HybridRobot
    carry: dict[str, dict[str, SimulationResult]]
    reach: SimulationResult
    target: np.ndarray
    goal: np.ndarray
    settings: dict[str, Any]
    wall_time: dict[str, Any]

    def metrics(self) -> dict[str, Any]:
        """Every run's metrics and wall time, JSON-ready."""
        carry = {
            name: {mode: carry_metrics(run) for mode, run in runs.items()}
            for name, runs in self.carry.items()
        }
        out = {
            "settings": self.settings,
            "carry": carry,
            "reach": reach_metrics(self.reach, self.target),
            "wall_time_s": self.wall_time,
        }
        plain: dict[str, Any] = json_ready(out)
        return plain


def run_hybrid_study(
    controllers: Sequence[str] = FINGER_CONTROLLERS,
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = 3.0,
    reach_t_final: float = REACH_T_FINAL,
    control_dt: float = 1e-3,
    displacement: Sequence[float] = HAND_PATH,
    robot: HybridRobot | None = None,
    progress: Progress | None = None,
) -> HybridRuns:
    """Run the carry scenario for each finger controller (moving, holding) and the reach.

    Args:
        controllers: the finger's controllers, registered names.
        arm: the finger (None robot: carried by :func:`panda_finger`).
        t_final: simulated time of a carry run [s].
        reach_t_final: simulated time of the reach [s].
        control_dt: control period [s].
        displacement: the hand's path in the world frame [m].
        robot: the robot carrying the finger (None: the Panda carrying ``arm``).
        progress: called with ``"hybrid/controller/mode"`` after each carry run and
            ``"hybrid/reach"`` after the reach.

    Raises:
        InvalidParameterError: an unknown controller name.
    """
    for name in controllers:
        CONTROLLERS[name]  # an unknown name fails before any run
    the_robot = panda_finger(arm) if robot is None else robot
    carry = run_grid(
        product(controllers, CARRY_MODES),
        lambda name, mode: run_carry(
            name,
            moving=mode == "moving",
            robot=the_robot,
            t_final=t_final,
            control_dt=control_dt,
            displacement=displacement,
        ),
        label="hybrid/{}/{}".format,
        progress=progress,
    )
    reach = run_grid(
        [("reach",)],
        lambda _: run_reach(robot=the_robot, t_final=reach_t_final, control_dt=control_dt),
        label="hybrid/{}".format,
        progress=progress,
    )
    (reached,) = reach.values()
    result, target, goal = reached.value
    settings = {
        "robot": repr(the_robot),
        "t_final_s": t_final,
        "reach_t_final_s": reach_t_final,
        "control_dt_s": control_dt,
        "hand_path_m": list(displacement),
        "controllers": list(controllers),
    }
    wall_time = {"carry": carry.wall_times_nested(), "reach": reached.wall_time}
    return HybridRuns(the_robot, carry.values_nested(), result, target, goal, settings, wall_time)
