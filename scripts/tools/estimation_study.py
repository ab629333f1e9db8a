"""The figures of docs/estimation.md: online estimation and adaptation on the paper's ramp.

The plant's stiffness drifts ×1.2 over [0.5, 1.5] s (``stiffness=1.2@0.5:1.5``) while the
paper's MPC (``softmpc.AnalyticMPC`` on the nominal arm) tracks the ramp from samples of q
with σ = 1 mrad noise. It reports:

1. the EKF adapting the stiffness: when its estimate is within 5 % of the truth for good,
   its worst error from 2.5 s on, and the MPC's RMS curvature error over [0.5, 3] s with
   adaptation (``update_model`` every period) and without (the exact state; an EKF without
   adaptation, tuned for the model error; the real-time loop's linear Kalman filter);
2. the EKF's update time per sample, median and p99, wall and CPU, with the load average
   and the time of one evaluation of the arm's dynamics in the same run (a ratio that
   the machine's load affects less);
3. wrong noise settings: the measurement noise told to the filter ×10 and ×0.1, and the
   process noise (acceleration) ×10 and ×0.1;
4. the MHE on the same run;
5. a pressure plant (PressureLag chambers, no pressure sensor) whose chamber gain drifts
   ×0.8: the pressures estimated from q and the commands, the gain adapted.

    python scripts/tools/estimation_study.py [--figure docs/figures/estimation_drift.png]
        [--skip-mhe] [--json FILE] [--timing-only]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

import softmpc
from softmpc.estimators import ESTIMATORS, ExtendedKalmanFilter
from softmpc.estimators.drift import Drift, DriftRun, run_drifting
from softmpc.estimators.feedback import EstimatedFeedback
from softmpc.model.actuators import PressureLag
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant

ARM = softmpc.PAPER_ARM
NOISE = 1e-3
DRIFT = [Drift.parse("stiffness=1.2@0.5:1.5")]
T_FINAL = 3.0


def rms_error(run: DriftRun) -> float:
    """RMS curvature error over [0.5, 3] s (from the drift's start) [rad]."""
    window = run.t >= 0.5
    return float(np.sqrt(np.mean((run.q - run.q_ref)[window] ** 2)))


def closed_loop(estimator: Any, adapt: bool = True) -> tuple[DriftRun, dict[str, np.ndarray]]:
    """The MPC fed by ``estimator`` on the drifting arm."""
    feedback = EstimatedFeedback(
        softmpc.AnalyticMPC(CurvatureDynamics(ARM)), estimator, noise=NOISE, seed=1, adapt=adapt
    )
    run = run_drifting(ARM, feedback, softmpc.paper_ramp, DRIFT, t_final=T_FINAL)
    return run, feedback.history()


def tracking(run: DriftRun, history: dict[str, np.ndarray]) -> dict[str, float]:
    """When the stiffness estimate is within 5 % for good, its worst error from 2.5 s on."""
    t = run.t[:-1]
    truth = np.array([ARM.stiffness * DRIFT[0].factor_at(tk) for tk in t])
    relative = np.abs(history["parameters"] / truth - 1.0).max(axis=1)
    outside = np.nonzero(relative > 0.05)[0]
    settled = 0.0 if outside.size == 0 else float(t[outside[-1]] + 1e-3)
    return {
        "within_5_percent_from": settled,
        "worst_after_2_5": float(relative[t >= 2.5].max()),
        "worst_during_drift": float(relative[(t >= 0.5) & (t <= 1.5)].max()),
    }


def update_times(run: DriftRun, history: dict[str, np.ndarray]) -> dict[str, float]:
    """The EKF's update, replayed on the run's samples: wall and CPU time per call [µs]."""
    ekf = ExtendedKalmanFilter(Plant(CurvatureDynamics(ARM)), dt=1e-3, adapt="stiffness")
    rng = np.random.default_rng(1)
    samples = run.q[:-1] + rng.normal(0.0, NOISE, run.q[:-1].shape)
    wall, cpu = [], []
    dynamics = CurvatureDynamics(ARM)
    model_wall = []
    with threadpool_limits(limits=1, user_api="blas"):
        ekf.update(samples[0])
        for k in range(1, samples.shape[0]):
            w0, c0 = time.perf_counter(), time.thread_time()
            ekf.update(samples[k], run.u[k - 1])
            cpu.append(time.thread_time() - c0)
            wall.append(time.perf_counter() - w0)
            w0 = time.perf_counter()
            dynamics.mass_matrix_and_bias(samples[k], history["dq"][k])
            model_wall.append(time.perf_counter() - w0)
    w, c, m = (np.array(a) * 1e6 for a in (wall, cpu, model_wall))
    return {
        "wall_median": float(np.median(w)),
        "wall_p99": float(np.percentile(w, 99)),
        "cpu_median": float(np.median(c)),
        "cpu_p99": float(np.percentile(c, 99)),
        "model_median": float(np.median(m)),
        "load": os.getloadavg()[0],
    }


def pressure_study() -> dict[str, float]:
    """Chambers with a lag and no sensor, their gain drifting ×0.8 over [0.5, 1.5] s, under
    pressure steps: the estimated pressures' error and the gain's."""
    lag = PressureLag(gain=1e-6, tau_up=0.03, tau_down=0.05)
    arm = dataclasses.replace(ARM, actuator=lag)
    ekf = ExtendedKalmanFilter(Plant(CurvatureDynamics(arm)), dt=1e-3, adapt="gain")
    steps = np.array([[3e4, 5e4], [6e4, 2e4], [4.5e4, 4.5e4], [2e4, 6e4]])

    class Steps:
        def reset(self) -> None:
            self.k = 0

        def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Any) -> np.ndarray:
            return steps[int(t / 0.25) % len(steps)].copy()

    feedback = EstimatedFeedback(Steps(), ekf, noise=NOISE, seed=2, adapt=False)
    drift = [Drift.parse("gain=0.8@0.5:1.5")]
    run = run_drifting(arm, feedback, lambda t: np.zeros(2), drift, t_final=T_FINAL)
    history = feedback.history()
    t = run.t[:-1]
    truth = 1e-6 * np.array([drift[0].factor_at(tk) for tk in t])
    gain_error = np.abs(history["parameters"] / truth[:, None] - 1.0).max(axis=1)
    z_error = np.abs(history["z"] - run.z[:-1]).max(axis=1)
    late = t >= 0.2
    return {
        "z_error_max": float(z_error[late].max()),
        "z_error_rms": float(np.sqrt(np.mean(z_error[late] ** 2))),
        "z_max": float(np.abs(run.z).max()),
        "gain_error_after_2_5": float(gain_error[t >= 2.5].max()),
        "gain_error_during_drift": float(gain_error[(t >= 0.5) & (t <= 1.5)].max()),
    }


def print_timing(timing: dict[str, float]) -> None:
    """The EKF's update-time line."""
    print(
        f"\nEKF update per sample (adapting the stiffness, {T_FINAL * 1000:.0f} samples): "
        f"wall median {timing['wall_median']:.1f} µs, p99 {timing['wall_p99']:.1f} µs; CPU "
        f"median {timing['cpu_median']:.1f} µs, p99 {timing['cpu_p99']:.1f} µs; one "
        f"mass_matrix_and_bias {timing['model_median']:.1f} µs (ratio "
        f"{timing['wall_median'] / timing['model_median']:.1f}); load average "
        f"{timing['load']:.2f}",
        flush=True,
    )


def figure(path: str, run: DriftRun, history: dict[str, np.ndarray], unadapted: DriftRun) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = run.t[:-1]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, color in enumerate(("tab:blue", "tab:orange")):
        truth = ARM.stiffness[i] * np.array([DRIFT[0].factor_at(tk) for tk in t])
        estimate = history["parameters"][:, i]
        spread = history["std"][:, 4 + i]
        top.plot(t, truth, color=color, linestyle="--", label=f"true stiffness{i + 1}")
        top.plot(t, estimate, color=color, label=f"EKF stiffness{i + 1}")
        top.fill_between(t, estimate - 2 * spread, estimate + 2 * spread, color=color, alpha=0.2)
    top.set_ylabel("stiffness [N·m/rad]")
    top.legend(loc="lower right", fontsize=8)
    top.set_ylim(0.06, 0.09)
    for label, r in (("with adaptation (EKF)", run), ("without (exact state)", unadapted)):
        bottom.plot(r.t, 1e3 * np.linalg.norm(r.q - r.q_ref, axis=1), label=label)
    bottom.set_ylabel("|q − q_ref| [mrad]")
    bottom.set_xlabel("t [s]")
    bottom.set_ylim(0, 5)
    bottom.legend(fontsize=8)
    fig.suptitle("stiffness ×1.2 over [0.5, 1.5] s, the paper's ramp, σ = 1 mrad")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figure", default=None, help="write the drift figure here (PNG)")
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    parser.add_argument("--skip-mhe", action="store_true", help="leave the MHE out (slow)")
    parser.add_argument(
        "--timing-only", action="store_true", help="only the EKF's update time (part 2)"
    )
    args = parser.parse_args()
    started = time.perf_counter()
    print(f"load average at the start: {os.getloadavg()[0]:.2f}", flush=True)
    nominal = Plant(CurvatureDynamics(ARM))
    report: dict[str, Any] = {}

    run, history = closed_loop(ExtendedKalmanFilter(nominal, dt=1e-3, adapt="stiffness"))
    if args.timing_only:
        print_timing(update_times(run, history))
        return
    exact = run_drifting(
        ARM, softmpc.AnalyticMPC(CurvatureDynamics(ARM)), softmpc.paper_ramp, DRIFT, t_final=T_FINAL
    )
    ekf_plain, _ = closed_loop(ExtendedKalmanFilter(nominal, dt=1e-3, acceleration=200.0))
    kalman, _ = closed_loop(ESTIMATORS.build("kalman", nominal, dt=1e-3, noise=NOISE))
    rows = {
        "MPC + EKF adapting the stiffness": rms_error(run),
        "MPC, exact state, no adaptation": rms_error(exact),
        "MPC + EKF without adaptation (acceleration 200)": rms_error(ekf_plain),
        "MPC + the real-time loop's Kalman filter": rms_error(kalman),
    }
    report["rms"] = rows
    report["tracking"] = tracking(run, history)
    print("\n| loop | RMS curvature error over [0.5, 3] s [mrad] | ratio to adapted |")
    print("|---|---:|---:|")
    adapted = rows["MPC + EKF adapting the stiffness"]
    for name, value in rows.items():
        print(f"| {name} | {1e3 * value:.3f} | {value / adapted:.2f} |")
    tr = report["tracking"]
    settled, during, late = (
        tr["within_5_percent_from"],
        100 * tr["worst_during_drift"],
        100 * tr["worst_after_2_5"],
    )
    print(
        f"\nEKF stiffness estimate: within 5 % of the truth from t = {settled:.3f} s on; worst "
        f"error during the drift {during:.2f} %, from 2.5 s on {late:.2f} %",
        flush=True,
    )

    timing = update_times(run, history)
    report["timing"] = timing
    print_timing(timing)

    print("\n| filter setting | within 5 % from [s] | worst error from 2.5 s | RMS [mrad] |")
    print("|---|---:|---:|---:|")
    report["settings"] = {}
    for label, settings in (
        ("as tuned (noise 1 mrad, acceleration 0.5)", {}),
        ("noise ×10", {"noise": 10 * NOISE}),
        ("noise ×0.1", {"noise": 0.1 * NOISE}),
        ("acceleration ×10", {"acceleration": 5.0}),
        ("acceleration ×0.1", {"acceleration": 0.05}),
    ):
        settings.setdefault("noise", NOISE)
        if label.startswith("as tuned"):
            r, h = run, history
        else:
            r, h = closed_loop(
                ExtendedKalmanFilter(nominal, dt=1e-3, adapt="stiffness", **settings)
            )
        tr = tracking(r, h)
        report["settings"][label] = {**tr, "rms": rms_error(r)}
        print(
            f"| {label} | {tr['within_5_percent_from']:.3f} | "
            f"{100 * tr['worst_after_2_5']:.2f} % | {1e3 * rms_error(r):.3f} |",
            flush=True,
        )

    if not args.skip_mhe:
        mhe = ESTIMATORS.build("mhe", nominal, dt=1e-3, noise=NOISE, adapt="stiffness")
        r, h = closed_loop(mhe)
        tr = tracking(r, h)
        times = 1e6 * h["update_time"]
        report["mhe"] = {
            **tr,
            "rms": rms_error(r),
            "update_median": float(np.median(times)),
            "update_p99": float(np.percentile(times, 99)),
            "solves": mhe.solves,
        }
        mhe_row = report["mhe"]
        print(
            f"\nMHE (window 100, a solve every 10 samples): within 5 % from "
            f"{mhe_row['within_5_percent_from']:.3f} s, worst from 2.5 s "
            f"{100 * mhe_row['worst_after_2_5']:.2f} %, RMS {1e3 * mhe_row['rms']:.3f} mrad; "
            f"update median {mhe_row['update_median']:.0f} µs, p99 {mhe_row['update_p99']:.0f} µs"
            f" (wall, load {os.getloadavg()[0]:.2f})",
            flush=True,
        )

    pressure = pressure_study()
    report["pressure"] = pressure
    print(
        f"\nPressure plant, gain ×0.8 over [0.5, 1.5] s, no pressure sensor: pressures within "
        f"{pressure['z_error_max']:.0f} Pa (RMS {pressure['z_error_rms']:.0f} Pa, of up to "
        f"{pressure['z_max']:.0f} Pa) from 0.2 s on; gain within "
        f"{100 * pressure['gain_error_during_drift']:.2f} % during the drift, "
        f"{100 * pressure['gain_error_after_2_5']:.2f} % from 2.5 s on"
    )
    if args.figure:
        figure(args.figure, run, history, exact)
        print(f"\nwrote {args.figure}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as stream:
            json.dump(report, stream, indent=2)
    print(
        f"\ndone in {time.perf_counter() - started:.0f} s; load average at the end "
        f"{os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
