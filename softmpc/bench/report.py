"""The bench's results as Markdown tables, and as a JSON file."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from softmpc._atomic import staged_file
from softmpc.bench.batch import batch_rows
from softmpc.bench.contact import contact_rows
from softmpc.bench.env_steps import env_steps_rows
from softmpc.bench.hybrid import hybrid_rows
from softmpc.bench.nmpc import nmpc_rows
from softmpc.bench.settings import BenchSettings
from softmpc.bench.soromox import soromox_rows
from softmpc.bench.spatial import spatial_rows

__all__ = ["format_table", "write_json"]


def _us(seconds: float) -> str:
    return f"{1e6 * seconds:.2f}"


def _step(seconds: float | None) -> str:
    return "none (Radau)" if seconds is None else f"{1e3 * seconds:g} ms"


def _machine_line(m: dict[str, Any]) -> str:
    load = m["load_average_1min"]
    load_text = "unknown" if load is None else f"{load:.2f}"
    core = "compiled core installed" if m.get("compiled_core", True) else "no compiled core"
    return (
        f"machine: {m['nproc']} cores, {m['cpu']}, load average {load_text}; "
        f"Python {m['python']}, NumPy {m['numpy']}, Pinocchio {m['pinocchio']}; {core}"
    )


def _per_call_rows(results: dict[str, Any]) -> list[str]:
    rows = [
        f"| Pinocchio crba + rnea (paper's arm) | {_us(results['pinocchio']['median_s'])} µs | "
        "bare calls of one evaluation |",
    ]
    for segments, calls in results["dynamics"].items():
        for name in ("forward", "mass_matrix", "bias", "forward_derivatives"):
            rows.append(
                f"| {name}, {segments} segments | {_us(calls[name]['median_s'])} µs | "
                "public API (validated input) |"
            )
    periods = results["periods"]
    t_state = periods["state"]["t_s"]
    for name, label in (("dp5", "DP5"), ("exprb43", "exprb43")):
        p = periods[name]
        substeps = f"{p['substeps']} substep{'s' if p['substeps'] != 1 else ''}"
        rows.append(
            f"| {label} control period in the compiled core | {_us(p['median_s'])} µs | "
            f"{substeps}, {p['evaluations']} evaluations: {_us(p['per_evaluation_s'])} µs "
            f"each; from the ramp's state at t = {t_state:g} s |"
        )
    for name, label in (
        ("mpc", "AnalyticMPC step, compiled core"),
        ("mpc_numpy", "AnalyticMPC step, NumPy (compiled=False)"),
        ("pid", "PID step"),
    ):
        c = results["controllers"][name]
        rows.append(
            f"| {label} | {_us(c['median_s'])} µs | p99 {_us(c['p99_s'])} µs over "
            f"{c['count']} calls |"
        )
    e = results["estimation"]
    u, m = e["ekf_update"], e["mass_matrix_and_bias"]
    rows.append(
        f"| EKF update, adapting the stiffness | {_us(u['median_s'])} µs | p99 "
        f"{_us(u['p99_s'])} µs over {u['count']} samples of the ramp; "
        f"{e['update_over_model']:.1f}x one mass_matrix_and_bias ({_us(m['median_s'])} µs) |"
    )
    return rows


def _scenario_row(s: dict[str, Any], label: str, note: str) -> str:
    return (
        f"| {s['t_final_s']:g} s MPC ramp, {label}, wall time | {s['wall_s']:.3f} s | "
        f"real-time factor {s['real_time_factor']:.3g}x (CPU time: "
        f"{s['real_time_factor_cpu']:.3g}x); {s['integrator']}, physics step "
        f"{_step(s['physics_dt_s'])}, {s['backend']} backend{note} |"
    )


def _scenario_rows(results: dict[str, Any]) -> list[str]:
    ref, default, dp5 = (
        results["scenario_reference"],
        results["scenario_default"],
        results["scenario_dp5"],
    )
    whole = f"over the whole {ref['t_final_s']:g} s"
    return [
        f"| {ref['t_final_s']:g} s MPC ramp, reference run, wall time | {ref['wall_s']:.3f} s | "
        f"{ref['integrator']} at {_step(ref['physics_dt_s'])}: the converged reference "
        "of the tip distances |",
        _scenario_row(default, "default simulate()", ""),
        f"| tip distance to the reference, default simulate() | "
        f"{1e6 * default['tip_distance_to_reference_m']:.3g} µm | {whole} |",
        _scenario_row(dp5, "integrator='dp5'", "; the paper's (softmpc reproduce)"),
        f"| tip distance to 4x finer DP5, integrator='dp5' | "
        f"{1e6 * dp5['tip_distance_to_reference_m']:.3g} µm | {whole} |",
    ]


def _compiled_loop_rows(results: dict[str, Any]) -> list[str]:
    rows = []
    for name, label in (("mpc", "MPC"), ("pid", "PID")):
        runs = results["compiled_loop"][name]
        for key, how in (("compiled", "compiled loop"), ("python", "controller in Python")):
            s = runs[key]
            rows.append(
                f"| {s['t_final_s']:g} s {label} ramp, {how}, wall time | {s['wall_s']:.3f} s | "
                f"real-time factor {s['real_time_factor']:.3g}x; controller "
                f"{100 * s['controller_share']:.3g} % of the wall time, median "
                f"{_us(s['controller_time_median_s'])} µs per step"
                + (f"; {runs['speedup']:.2f}x the Python controller's" if key == "compiled" else "")
                + " |"
            )
    return rows


def _pneumatic_rows(results: dict[str, Any], part: str = "pneumatic") -> list[str]:
    if part not in results:
        return []
    pneumatic = results[part]
    ref, compiled, numpy = pneumatic["reference"], pneumatic["compiled"], pneumatic["numpy"]
    rows = []
    for s, note in (
        (compiled, ""),
        (numpy, f"; {pneumatic['numpy_over_compiled']:.2f}x the compiled core's wall time"),
    ):
        rows.append(
            f"| {s['t_final_s']:g} s {part} ramp, default simulate(), {s['backend']} "
            f"backend, wall time | {s['wall_s']:.3f} s | real-time factor "
            f"{s['real_time_factor']:.3g}x (CPU time: {s['real_time_factor_cpu']:.3g}x); "
            f"{s['integrator']}, physics step {_step(s['physics_dt_s'])}; MPC through the "
            f"inverse map {s['controller_time_total_s']:.3f} s of it{note} |"
        )
    rows.append(
        f"| tip distance to 4x finer DP5, {part} ramp | "
        f"{1e6 * compiled['tip_distance_to_reference_m']:.3g} µm | {ref['integrator']} at "
        f"{_step(ref['physics_dt_s'])} ({ref['wall_s']:.2f} s); the NumPy path's run is "
        f"{1e6 * pneumatic['tip_distance_numpy_m']:.2g} µm from the compiled one |"
    )
    return rows


def _other_rows(results: dict[str, Any]) -> list[str]:
    numpy = results["numpy_backend"]
    s = numpy["scenario"]
    b = results["baseline"]
    rows = [
        f"| forward, 2 segments, backend='numpy' | {_us(numpy['forward']['median_s'])} µs | "
        f"{numpy['forward_numpy_over_compiled']:.2f}x the compiled backend's time |",
        f"| {s['t_final_s']:g} s MPC ramp, default simulate(), backend='numpy' | "
        f"{s['wall_s']:.3f} s | real-time factor {s['real_time_factor']:.3g}x; "
        f"{numpy['scenario_numpy_over_compiled']:.2f}x the compiled backend's wall time "
        "(one run) |",
        f"| SymPy closed form, forward | {_us(b['forward']['median_s'])} µs | lambdified with "
        f"cse; derived in {b['derive_and_lambdify_s']:.2f} s; "
        f"{b['sympy_over_softmpc']:.2f}x softmpc's time |",
    ]
    if "sweep" in results:
        w = results["sweep"]
        rows.append(
            f"| sweep throughput | {w['serial_per_s']:.2f} / {w['cluster_per_s']:.2f} sim/s | "
            f"serial / {w['workers']}-worker LocalCluster ({w['speedup']:.2f}x) |"
        )
        rows.append(
            f"| sweep throughput, batched tasks | {w['serial_batched_per_s']:.2f} / "
            f"{w['cluster_batched_per_s']:.2f} sim/s | serial / cluster; "
            f"{w['batched_over_per_point_serial']:.2f}x / "
            f"{w['batched_over_per_point_cluster']:.2f}x the per-point tasks' throughput "
            "(reported, no target) |"
        )
    if "fit_jacobian" in results:
        g = results["fit_jacobian"]
        sens, fd = g["sensitivity"], g["fd"]
        rows.append(
            f"| fit, 6 parameters, {g['record_s']:g} s record, jacobian='sensitivity' | "
            f"{sens['wall_s']:.2f} s | {sens['evaluations']} evaluations, "
            f"{sens['jacobians']} Jacobians; jacobian='fd': {fd['wall_s']:.2f} s "
            f"({fd['evaluations']} and {fd['jacobians']}); {g['speedup']:.1f}x; estimates "
            f"within {g['max_difference_in_stderr']:.2g} standard errors |"
        )
    if "identification" in results:
        f = results["identification"]
        ours, base = f["softmpc"], f["baseline"]
        stopped = "" if base["converged"] else ", stopped at its budget (a lower bound)"
        rows.append(
            f"| fit, 6 parameters, {f['record_s']:g} s record | {ours['wall_s']:.1f} s | "
            f"worst error {100 * ours['worst_error']:.2g} %; finite-difference least_squares "
            f"over NumPy: {base['wall_s']:.1f} s{stopped}, worst error "
            f"{100 * base['worst_error']:.2g} %; {f['speedup']:.1f}x |"
        )
    return rows


def format_table(results: dict[str, Any]) -> str:
    """The results of :func:`~softmpc.bench.run_benchmarks` as Markdown.

    The machine, a table of every figure, then a table of the targets, each ``met`` or
    ``MISSED``, and the bench's own wall time.
    """
    lines = [
        _machine_line(results["machine"]),
        "",
        "| measurement | median | note |",
        "|---|---:|---|",
        *_per_call_rows(results),
        *hybrid_rows(results),
        *_scenario_rows(results),
        *_compiled_loop_rows(results),
        *env_steps_rows(results),
        *batch_rows(results),
        *_pneumatic_rows(results),
        *_pneumatic_rows(results, "tendon"),
        *spatial_rows(results),
        *contact_rows(results),
        *nmpc_rows(results),
        *soromox_rows(results),
        *_other_rows(results),
        "",
        "| target | measured | limit | |",
        "|---|---:|---:|---|",
    ]
    for t in results["targets"]:
        if t["met"] is None:
            lines.append(
                f"| {t['name']} | skipped | {t['relation']} {t['limit']:g} {t['unit']} | skipped |"
            )
            continue
        lines.append(
            f"| {t['name']} | {t['value']:.3g} {t['unit']} | {t['relation']} {t['limit']:g} "
            f"{t['unit']} | {'met' if t['met'] else 'MISSED'} |"
        )
    lines.append("")
    scenario_time = results["settings"]["scenario_time"]
    if scenario_time != BenchSettings.scenario_time:
        lines.append(
            f"note: short settings (the ramp over {scenario_time:g} s, not the paper's "
            f"{BenchSettings.scenario_time:g} s): the targets are checked on these figures, "
            "but only the full `softmpc bench` measures them on the paper's scenario"
        )
    lines.append(f"total bench time: {results['total_wall_s']:.1f} s")
    return "\n".join(lines)


def write_json(results: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write the results as JSON, atomically (a temporary file renamed).

    Returns:
        The path written.

    Raises:
        ValueError: a figure is not finite (JSON has no NaN).
    """
    target = Path(path)
    with staged_file(target) as tmp:
        tmp.write_text(json.dumps(results, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return target
