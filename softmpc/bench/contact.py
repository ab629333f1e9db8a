"""The bench's contact part: the ``press`` scenario's speed and the cost of its contacts.

The press scenario (:data:`softmpc.references.SCENARIOS`, the paper's MPC clipped at
:data:`PRESS_LIMIT`) runs with the default integrator, timed as the ramp scenarios are;
the same controller and reference in free space, timed alike in the same run, give the
contacts' share. The cost of one evaluation of the contacts' generalized force (eq. (C4)
of docs/contact.md) at the pressed rest, on the compiled core and in NumPy, is set
against one forward dynamics call.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softmpc.bench.scenarios import _timed_run
from softmpc.bench.settings import BenchSettings
from softmpc.bench.timing import time_call
from softmpc.controllers.for_plant import plant_controller
from softmpc.model.arm import PAPER_ARM
from softmpc.model.contact.environment import PlantEnvironment
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant
from softmpc.references import SCENARIOS
from softmpc.sim.loop import simulate
from softmpc.sim.result import SimulationResult
from softmpc.studies.run import run_scenario

__all__ = ["PRESS_LIMIT", "bench_contact", "contact_rows"]

PRESS_LIMIT = 0.1
"""The press scenario's torque limit [N·m] (the paper's MPC unlimited presses the table
with tens of newtons: its tracking stiffness, not the contact, sets the force)."""


def _press(t_final: float) -> SimulationResult:
    return run_scenario("press", "mpc", t_final=t_final, tau_min=-PRESS_LIMIT, tau_max=PRESS_LIMIT)


def _free_space(t_final: float) -> SimulationResult:
    """The press scenario's controller and reference without its table."""
    plant = Plant(CurvatureDynamics(PAPER_ARM))
    controller = plant_controller("mpc", plant, dt=1e-3, tau_min=-PRESS_LIMIT, tau_max=PRESS_LIMIT)
    return simulate(plant, controller, SCENARIOS["press"].planar_reference, t_final)


def bench_contact(settings: BenchSettings) -> dict[str, Any]:
    """The press scenario's figures (:func:`~softmpc.bench.scenarios.bench_ramp`'s) among its
    table and in free space, and the contacts' evaluation cost.

    Returns:
        ``press`` and ``free_space`` (the timed runs' figures, plus ``peak_force_n`` and
        ``final_force_n`` for the press), ``contact_cost_per_period_s`` (the wall-time
        difference per control period), ``evaluation`` (``compiled_s`` and ``numpy_s`` per
        call of Q(q, q̇) when the core covers the contacts, ``numpy_s`` alone otherwise,
        and ``forward_s``, one forward dynamics call on the compiled backend).
    """
    results: dict[str, SimulationResult] = {}

    def pressed(t_final: float) -> SimulationResult:
        results["press"] = _press(t_final)
        return results["press"]

    press = _timed_run(settings, pressed, "compiled", None)
    force = results["press"].contacts
    assert force is not None  # the press scenario has its table
    press["peak_force_n"] = float(force.total_force.max())
    press["final_force_n"] = float(force.total_force[-1])
    free = _timed_run(settings, _free_space, "compiled", None)
    periods = round(settings.scenario_time / 1e-3)
    return {
        "press": press,
        "free_space": free,
        "contact_cost_per_period_s": (press["wall_s"] - free["wall_s"]) / periods,
        "evaluation": _evaluation(settings),
    }


def _evaluation(settings: BenchSettings) -> dict[str, Any]:
    """Q(q, q̇) at a pressed state of the press scenario, per call [s]."""
    spec = SCENARIOS["press"]
    assert spec.environment is not None
    dyn = CurvatureDynamics(PAPER_ARM)
    environment = PlantEnvironment(dyn, spec.environment(PAPER_ARM))
    q, dq = np.array([0.85, 0.93]), np.array([0.01, -0.02])
    figures: dict[str, Any] = {
        "numpy_s": time_call(lambda: environment.generalized_force(q, dq), settings.repeats),
        "forward_s": time_call(lambda: dyn.forward(q, dq, np.zeros(2)), settings.repeats),
        "touching": bool(environment.contacts(q, dq).active.any()),
    }
    core = environment.compiled(dyn)
    if core is not None:
        figures["compiled_s"] = time_call(lambda: core.generalized_force(q, dq), settings.repeats)
    return figures


def contact_rows(results: dict[str, Any]) -> list[str]:
    """The contact part's rows of the bench's Markdown table."""
    contact = results["contact"]
    press, free, evaluation = contact["press"], contact["free_space"], contact["evaluation"]
    rows = [
        f"| {press['t_final_s']:g} s press scenario (MPC, τ within ±{PRESS_LIMIT:g} N·m, onto "
        f"a table), default simulate(), wall time | {press['wall_s']:.3f} s | real-time "
        f"factor {press['real_time_factor']:.3g}x; {press['integrator']}; peak contact "
        f"force {press['peak_force_n']:.3g} N, final {press['final_force_n']:.3g} N |",
        f"| the same run in free space (no table) | {free['wall_s']:.3f} s | real-time factor "
        f"{free['real_time_factor']:.3g}x; the contacts cost "
        f"{1e6 * contact['contact_cost_per_period_s']:.3g} µs per control period |",
    ]
    compiled = evaluation.get("compiled_s")
    core = "" if compiled is None else f"compiled core {1e6 * compiled['median_s']:.3g} µs, "
    rows.append(
        f"| contacts' Q(q, q̇), press table, touching: {evaluation['touching']} | "
        f"{1e6 * evaluation['numpy_s']['median_s']:.3g} µs (NumPy) | {core}forward dynamics "
        f"{1e6 * evaluation['forward_s']['median_s']:.3g} µs |"
    )
    return rows
