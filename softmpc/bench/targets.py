"""The performance targets ``softmpc bench`` checks, each a limit on one measured figure."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from softmpc.bench.nmpc import STIFF_CASE
from softmpc.bench.soromox import soromox_speedup

__all__ = ["TARGETS", "Target", "forward_s"]


@dataclass(frozen=True)
class Target:
    """A limit on one figure of the bench's results.

    Attributes:
        name: what is limited, as the table shows it.
        unit: the unit of ``limit`` and of the measured value (``"x"`` for a ratio).
        limit: the limit, in ``unit``.
        at_most: True: the measured value must be <= limit; False: >= limit.
        measure: the results of :func:`~softmpc.bench.run_benchmarks` -> the value, in
            ``unit``, or None when the figure was skipped (an optional dependency missing).
    """

    name: str
    unit: str
    limit: float
    at_most: bool
    measure: Callable[[dict[str, Any]], float | None]

    def check(self, results: dict[str, Any]) -> dict[str, Any]:
        """The measured value against the limit (a non-finite value is never met).

        Returns:
            ``{"name", "value", "limit", "relation", "unit", "met"}``; a skipped figure has
            value None and ``met`` None.
        """
        measured = self.measure(results)
        row: dict[str, Any] = {
            "name": self.name,
            "value": None,
            "limit": self.limit,
            "relation": "<=" if self.at_most else ">=",
            "unit": self.unit,
            "met": None,
        }
        if measured is None:
            return row
        value = float(measured)
        met = value <= self.limit if self.at_most else value >= self.limit
        return {**row, "value": value, "met": bool(met and math.isfinite(value))}


def _baseline_figure(results: dict[str, Any], key: str) -> float | None:
    """A figure of the CasADi + IPOPT baseline, None when it was skipped."""
    baseline = results["nmpc"]["baseline"]
    return None if "skipped" in baseline else float(baseline[key])


def _stiff_figure(results: dict[str, Any], key: str) -> float:
    """A figure of NonlinearMPC's run on the 8-segment arm at the stiff arm's velocity
    weight (:data:`softmpc.bench.nmpc.STIFF_CASE`)."""
    return float(results["nmpc"]["steps"][STIFF_CASE][key])


def forward_s(results: dict[str, Any], segments: int) -> float:
    """The measured ``forward`` of an arm of ``segments`` segments [s per call]."""
    return float(results["dynamics"][str(segments)]["forward"]["median_s"])


TARGETS: tuple[Target, ...] = (
    Target(
        "forward / bare Pinocchio calls",
        "x",
        3.0,
        True,
        lambda r: forward_s(r, 2) / r["pinocchio"]["median_s"],
    ),
    Target(
        "3 s MPC ramp, default simulate(), real-time factor",
        "x",
        15.0,
        False,
        lambda r: r["scenario_default"]["real_time_factor"],
    ),
    Target(
        "3 s MPC ramp, default simulate(), tip distance to the converged reference",
        "µm",
        1.0,
        True,
        lambda r: 1e6 * r["scenario_default"]["tip_distance_to_reference_m"],
    ),
    Target(
        "3 s MPC ramp, integrator='dp5', tip distance to 4x finer DP5",
        "µm",
        1.0,
        True,
        lambda r: 1e6 * r["scenario_dp5"]["tip_distance_to_reference_m"],
    ),
    Target(
        "Gymnasium env steps per CPU second (one core), 2 segments, MPC ramp's commands",
        "1/s",
        20000.0,
        False,
        lambda r: r["env_steps"]["env"]["steps_per_cpu_s"] if "env" in r["env_steps"] else math.nan,
    ),
    Target(
        "vector env over SyncVectorEnv of the single env, env-steps/s, N = 64, random actions",
        "x",
        10.0,
        False,
        lambda r: r["batch"].get("vector_over_sync_default") if "batch" in r else None,
    ),
    Target(
        "3 s pneumatic ramp, default simulate(), real-time factor",
        "x",
        10.0,
        False,
        lambda r: r["pneumatic"]["compiled"]["real_time_factor"],
    ),
    Target(
        "3 s pneumatic ramp, default simulate(), tip distance to 4x finer DP5",
        "µm",
        1.0,
        True,
        lambda r: 1e6 * r["pneumatic"]["compiled"]["tip_distance_to_reference_m"],
    ),
    Target(
        "3 s tendon ramp (the tendon finger, μ = 0.1), default simulate(), real-time factor",
        "x",
        10.0,
        False,
        lambda r: r["tendon"]["compiled"]["real_time_factor"] if "tendon" in r else None,
    ),
    Target(
        "3 s tendon ramp, default simulate(), tip distance to 4x finer DP5",
        "µm",
        1.0,
        True,
        lambda r: (
            1e6 * r["tendon"]["compiled"]["tip_distance_to_reference_m"] if "tendon" in r else None
        ),
    ),
    Target(
        "spatial forward (2 elongating segments) / bare Pinocchio calls",
        "x",
        3.0,
        True,
        lambda r: r["spatial"]["forward"]["forward_over_bare"],
    ),
    Target(
        "3 s spatial MPC ramp (the paper's arm of spatial segments), default simulate(), "
        "real-time factor",
        "x",
        10.0,
        False,
        lambda r: r["spatial"]["mpc"]["real_time_factor"],
    ),
    Target(
        "3 s spatial MPC ramp, default simulate(), tip distance to 4x finer DP5",
        "µm",
        1.0,
        True,
        lambda r: 1e6 * r["spatial"]["mpc"]["tip_distance_to_reference_m"],
    ),
    Target(
        "3 s press scenario (MPC, τ within ±0.1 N·m, onto a table), default simulate(), "
        "real-time factor",
        "x",
        5.0,
        False,
        lambda r: r["contact"]["press"]["real_time_factor"],
    ),
    Target(
        "MPC step, NumPy (compiled=False), median",
        "µs",
        50.0,
        True,
        lambda r: 1e6 * r["controllers"]["mpc_numpy"]["median_s"],
    ),
    Target(
        "MPC step in the compiled loop (the law's time in the core), median",
        "µs",
        10.0,
        True,
        lambda r: 1e6 * r["compiled_loop"]["mpc"]["compiled"]["controller_time_median_s"],
    ),
    Target(
        "3 s MPC ramp, compiled loop, the controller's share of the wall time",
        "%",
        20.0,
        True,
        lambda r: 100.0 * r["compiled_loop"]["mpc"]["compiled"]["controller_share"],
    ),
    Target(
        "3 s MPC ramp, real-time factor, compiled loop / the MPC in Python",
        "x",
        2.0,
        False,
        lambda r: r["compiled_loop"]["mpc"]["speedup"],
    ),
    Target(
        "NonlinearMPC step (N = 20, h = 5 ms), 2 segments, median",
        "µs",
        500.0,
        True,
        lambda r: 1e6 * r["nmpc"]["steps"]["2"]["median_s"],
    ),
    Target(
        "NonlinearMPC, 8 segments at w_q̇ = 1e-3, closed-loop ramp: fallbacks",
        "",
        0.0,
        True,
        lambda r: _stiff_figure(r, "fallbacks"),
    ),
    Target(
        "CasADi + IPOPT solve / NonlinearMPC step, the same problem",
        "x",
        20.0,
        False,
        lambda r: _baseline_figure(r, "ipopt_over_rti_step"),
    ),
    Target(
        "optimal cost, NonlinearMPC converged vs IPOPT, relative difference",
        "",
        1e-4,
        True,
        lambda r: _baseline_figure(r, "cost_relative_difference"),
    ),
    Target(
        "SoRoMoX spatial PCS / softmpc, wall time per simulated second, the same arm and motion",
        "x",
        20.0,
        False,
        soromox_speedup,
    ),
    Target(
        "forward, 8 segments / 2 segments",
        "x",
        3.0,
        True,
        lambda r: forward_s(r, 8) / forward_s(r, 2),
    ),
    Target(
        "Panda + finger: HybridRobot.forward / bare Pinocchio calls",
        "x",
        3.0,
        True,
        lambda r: r["hybrid"]["forward_over_bare"],
    ),
    Target(
        "forward_derivatives / forward, 2 segments",
        "x",
        10.0,
        True,
        lambda r: float(r["dynamics"]["2"]["forward_derivatives"]["median_s"]) / forward_s(r, 2),
    ),
    Target(
        "SymPy closed form / softmpc, forward",
        "x",
        3.0,
        False,
        lambda r: r["baseline"]["sympy_over_softmpc"],
    ),
    Target(
        "softmpc.fit, 6 parameters: fd Jacobian / sensitivity Jacobian wall time",
        "x",
        5.0,
        False,
        lambda r: r["fit_jacobian"]["speedup"],
    ),
    Target(
        "softmpc.fit, sensitivity vs fd estimates, largest difference",
        "σ",
        0.1,
        True,
        lambda r: r["fit_jacobian"]["max_difference_in_stderr"],
    ),
    Target(
        "EKF update per sample (adapting the stiffness), p99",
        "µs",
        100.0,
        True,
        lambda r: 1e6 * r["estimation"]["ekf_update"]["p99_s"],
    ),
)
"""Every target, in the order of the table."""
