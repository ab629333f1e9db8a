"""One closed-loop run by name: a scenario and a registered controller, and its files.

:func:`run_scenario` simulates a scenario of :data:`softmpc.references.SCENARIOS` with a
controller of :data:`softmpc.controllers.CONTROLLERS` (built with its defaults, on the
arm's own dynamics, so model and plant agree, and made to command the arm's actuator by
:func:`~softmpc.controllers.for_plant.plant_controller`); :func:`result_metrics` gives the run's
metrics as JSON-ready values; :func:`write_run` saves it with its figures and
:func:`write_replay_file` as an HTML replay. ``softmpc run`` and ``softmpc view`` are
these functions; the studies (:mod:`softmpc.studies.paper`, ...) make their runs through
:func:`run_scenario` too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from softmpc._atomic import staged_directory, staged_file
from softmpc.analysis.metrics import compute_metrics
from softmpc.controllers.for_plant import plant_controller
from softmpc.controllers.pressure_loop import LOOP_GAIN
from softmpc.controllers.registry import require_torque_input
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.hybrid import HybridRobot
from softmpc.model.plant import Plant
from softmpc.references import SCENARIOS, Scenario
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult

__all__ = [
    "check_scenario_fits",
    "json_ready",
    "require_torque_input",
    "result_metrics",
    "run_scenario",
    "write_replay_file",
    "write_run",
]


def check_scenario_fits(scenario: str, arm: SoftArm) -> Scenario:
    """The scenario ``scenario``, refused unless its reference fits ``arm``.

    Raises:
        InvalidParameterError: an unknown scenario, or an arm with another number of
            segments than the reference has components.
    """
    if scenario not in SCENARIOS:
        raise InvalidParameterError(
            f"scenario must be one of {sorted(SCENARIOS)}, got {scenario!r}"
        )
    spec = SCENARIOS[scenario]
    if spec.spatial != arm.is_spatial:
        given, other = ("spatial", "planar") if arm.is_spatial else ("planar", "spatial")
        fitting = sorted(k for k, s in SCENARIOS.items() if s.spatial == arm.is_spatial)
        raise InvalidParameterError(
            f"the {scenario} scenario is for {other} arms, got a {given} arm; its scenarios "
            f"are {fitting}"
        )
    if spec.spatial:
        return spec
    size = np.shape(spec.reference_of(arm)(0.0))[0]
    fingers = spec.fingers
    if size != arm.n_segments * fingers:
        each = "" if fingers == 1 else f" ({fingers} fingers of {size // fingers})"
        raise InvalidParameterError(
            f"the {scenario} scenario (eq. {spec.equation}) is for {size // fingers} "
            f"segments{each}, got an arm with {arm.n_segments}"
        )
    return spec


def run_scenario(
    scenario: str,
    controller: str,
    *,
    t_final: float,
    arm: SoftArm = PAPER_ARM,
    control_dt: float = 1e-3,
    physics_dt: float | None = None,
    integrator: str | None = None,
    tau_min: npt.ArrayLike | None = None,
    tau_max: npt.ArrayLike | None = None,
    loop_gain: float = LOOP_GAIN,
    pressure_limit: npt.ArrayLike | None = None,
    environment: Sequence[Any] | None = None,
) -> SimulationResult:
    """One closed-loop run, from straight and at rest.

    The controller commands the arm's actuator as
    :func:`~softmpc.controllers.for_plant.plant_controller` builds it
    (through the inverse static map of pressure chambers, a pressure loop around valves).

    Args:
        scenario: a key of :data:`softmpc.references.SCENARIOS` (``ramp``, ``sine``, and
            ``press``, ``push``, ``wall`` among the obstacles of their scene, sized to the
            arm; ``hold``: two copies of the arm on its scene's palm).
        controller: a registered controller name (``mpc``, ``pid``, ...).
        t_final: simulated time [s].
        arm: the arm (plant and, for a model-based controller, model); as many segments
            as the scenario's reference has components.
        control_dt: control period [s].
        physics_dt: plant step [s] (None: :func:`softmpc.sim.loop.default_physics_step`).
        integrator: the plant integrator's name (None: :func:`softmpc.simulate`'s default).
        tau_min: lower input limit [N·m] (scalar or (n,)), or None for none (the
            scenario's own box, :attr:`~softmpc.references.Scenario.tau_limit`, if it has
            one and the controller takes limits).
        tau_max: upper input limit [N·m], or None; give both or neither.
        loop_gain: the pressure loop's gain k around a valve (``plant_controller``).
        pressure_limit: the highest pressure a valve's loop asks for [Pa] (None: the
            supply's).
        environment: the run's fixed obstacles (Plane, Sphere, Cylinder, Box) and free
            objects (RigidObject), replacing a contact scenario's own (None: the scenario's,
            free space for ramp and sine).

    Returns:
        The run.

    Raises:
        InvalidParameterError: an unknown scenario or controller name, an arm whose
            number of segments is not the reference's, bad times or limits, or a
            controller that needs limits built without them.
        SimulationDiverged, ControllerError: from :func:`softmpc.simulate`.
    """
    spec = check_scenario_fits(scenario, arm)
    plant = Plant(CurvatureDynamics(arm) if spec.hand is None else spec.hand(arm))
    if tau_min is None and tau_max is None and spec.tau_limit is not None:
        from softmpc.controllers import CONTROLLERS

        if controller in CONTROLLERS and CONTROLLERS[controller].limits != "refuse":
            tau_min, tau_max = -spec.tau_limit, spec.tau_limit  # the scenario's torque box
    ctrl = plant_controller(
        controller,
        plant,
        dt=control_dt,
        tau_min=tau_min,
        tau_max=tau_max,
        loop_gain=loop_gain,
        pressure_limit=pressure_limit,
    )
    options: dict[str, Any] = {} if integrator is None else {"integrator": integrator}
    if environment is not None:
        options["environment"] = environment
    elif spec.environment is not None:
        options["environment"] = spec.environment(arm)
    return simulate(
        plant,
        ctrl,
        spec.reference_of(arm),
        t_final,
        control_dt=control_dt,
        physics_dt=physics_dt,
        **options,
    )


def json_ready(value: Any) -> Any:
    """A JSON-ready copy: arrays to lists, NumPy scalars to Python numbers."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def result_metrics(result: SimulationResult) -> dict[str, Any]:
    """:func:`softmpc.analysis.metrics.compute_metrics` of a run, as JSON-ready values.

    For a robot's run, those of its arm's part (:meth:`SimulationResult.soft`) and the
    rigid joints' largest tracking error ``rigid_error_max`` [rad or m], largest torque
    ``rigid_torque_max_abs`` and the world tip's final position ``tip_world_final_m``.
    """
    metrics = compute_metrics(result.soft())
    if result.n_rigid and result.tip_world is not None:
        q_r, _, q_r_ref = result.rigid()
        metrics["rigid_error_max"] = float(np.max(np.abs(q_r - q_r_ref)))
        metrics["rigid_torque_max_abs"] = np.max(np.abs(result.tau[:, : result.n_rigid]), axis=0)
        metrics["tip_world_final_m"] = result.tip_world[-1]
    plain: dict[str, Any] = json_ready(metrics)
    return plain


def write_replay_file(
    result: SimulationResult,
    arm: SoftArm | HybridRobot,
    path: str | PathLike[str],
    *,
    force: bool = False,
) -> Path:
    """Write one run's HTML replay atomically (:func:`softmpc.viz.replay.write_replay`;
    ``arm`` may be the HybridRobot that carried it).

    Raises:
        OutputExistsError: ``path`` exists and ``force`` is false.
    """
    from softmpc.viz.replay import write_replay  # the viewer only when writing a replay

    dest = Path(path)
    with staged_file(dest, force=force) as tmp:
        write_replay(result, arm, tmp)
    return dest


def write_run(
    result: SimulationResult,
    out: str | PathLike[str],
    *,
    name: str = "run",
    label: str = "run",
    force: bool = False,
) -> list[Path]:
    """Save one run into the folder ``out`` (staged): ``<name>.npz`` and its figures.

    Figures: ``curvature_segment<i>.png`` for each segment (a spatial arm's
    ``coordinate_<name>.png`` for each coordinate, ``coordinate_bx1.png``, ...),
    ``curvature_error.png``,
    ``control_input.png``, ``tip_path.png``, and ``objective.png`` when the run has one
    (for a robot's run, of its arm's part; the ``.npz`` holds the whole run).

    Args:
        result: the run.
        out: the output folder.
        name: the stem of the ``.npz`` file.
        label: the run's name in the legends (``mpc``/``pid`` get their colours).
        force: replace an existing ``out``.

    Returns:
        The files written.
    """
    from softmpc.analysis.plots import (  # matplotlib only when drawing
        control_input_figure,
        curvature_error_figure,
        curvature_figure,
        objective_figure,
        save_figure,
        tip_path_figure,
    )

    dest = Path(out)
    finger = result.soft()
    runs = {label: finger}
    coordinates = finger.coordinate_names
    if coordinates is None:
        figures = {
            f"curvature_segment{i + 1}.png": curvature_figure(runs, i + 1) for i in range(finger.n)
        }
    else:  # a spatial arm's coordinates, by name
        figures = {
            f"coordinate_{c}.png": curvature_figure(runs, i + 1) for i, c in enumerate(coordinates)
        }
    figures["curvature_error.png"] = curvature_error_figure(runs)
    figures["control_input.png"] = control_input_figure(runs)
    figures["tip_path.png"] = tip_path_figure(runs)
    if result.objective is not None:
        figures["objective.png"] = objective_figure(finger, label=label)
    names = [f"{name}.npz"]
    with staged_directory(dest, force=force) as tmp:
        result.save_npz(tmp / names[0])
        for fname, fig in figures.items():
            save_figure(fig, tmp / fname)
            names.append(fname)
    return [dest / n for n in names]
