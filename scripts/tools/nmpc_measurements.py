"""The figures docs/control.md quotes for NonlinearMPC, measured.

    python scripts/tools/nmpc_measurements.py            # everything (about a minute)
    python scripts/tools/nmpc_measurements.py --only step

Prints: the discretisation's error against the plant's own integrator over the horizon
(and classical RK4's growth at the same step), the controller's step time in closed loop
(median, p99) and the closed-loop figures (drop-in ramp against AnalyticMPC; pressure lag).
Only the public API.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import softmpc
from softmpc.controllers.nonlinear_mpc import rk4_step, rollout
from softmpc.references import constant


class CpuTimed:
    """A controller wrapped to record the CPU time of each call (time.thread_time).

    Wall time on a loaded machine counts the time other processes hold the core; the
    thread's CPU time does not, so both are printed.
    """

    def __init__(self, controller: softmpc.NonlinearMPC) -> None:
        self.controller = controller
        self.times: list[float] = []

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        start = time.thread_time()
        u = self.controller(t, q, dq, reference)  # type: ignore[arg-type]
        self.times.append(time.thread_time() - start)
        return u

    def reset(self) -> None:
        """Reset the controller."""
        self.controller.reset()
        self.times = []


class Held:
    """A controller that holds one command (the discretisation check)."""

    def __init__(self, u: np.ndarray) -> None:
        self.u = u

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return self.u

    def reset(self) -> None:
        """Nothing to reset."""


def discretisation(dyn: softmpc.CurvatureDynamics) -> None:
    """(N1) against simulate's exprb43 over 100 ms, and RK4 at h = 5 ms."""
    mpc = softmpc.NonlinearMPC(dyn)
    rng = np.random.default_rng(1)
    errors, motions = [], []
    for _ in range(20):
        q0, dq0 = rng.uniform(-0.6, 0.6, 2), rng.uniform(-2.0, 2.0, 2)
        u = rng.uniform(-0.05, 0.05, 2)
        ocp = mpc.ocp(0.0, q0, dq0, constant([0.0, 0.0]))
        X = rollout(ocp, np.tile(u, (mpc.N, 1)))
        plant = softmpc.simulate(dyn, Held(u), constant([0, 0]), 0.1, q0=q0, dq0=dq0)
        nodes = plant.q[:: round(mpc.h / 1e-3)]
        errors.append(float(np.abs(X[:, :2] - nodes).max()))
        motions.append(float(np.abs(nodes - q0).max()))
    relative = np.array(errors) / np.array(motions)
    print(
        "discretisation (N1) against simulate (exprb43), 20 random states "
        "(|q| <= 0.6 rad, |dq| <= 2 rad/s) and held commands (|u| <= 0.05 N·m), 100 ms: "
        f"max |q error| median {np.median(errors) * 1e3:.2f} mrad, worst "
        f"{max(errors) * 1e3:.2f} mrad; relative to the motion median {np.median(relative):.2%}, "
        f"worst {relative.max():.2%}"
    )
    x = np.array([0.2, 0.1, 0.0, 0.0])
    plant = softmpc.Plant(dyn)
    for k in range(1, 21):
        try:
            x = rk4_step(plant, x, np.zeros(2), mpc.h)
        except np.linalg.LinAlgError:
            print(f"classical RK4, h = 5 ms, from q = (0.2, 0.1) at rest: M(q) fails at step {k}")
            break
        print(f"classical RK4, h = 5 ms, step {k}: max |x| = {np.abs(x).max():.3g}")


def step_times(dyn: softmpc.CurvatureDynamics, t_final: float) -> None:
    """The controller's time per call in closed loop (simulate's controller_time)."""
    target = softmpc.tip_position([0.5, 0.5], softmpc.PAPER_ARM)
    cases = {
        "drop-in, ramp": (softmpc.NonlinearMPC(dyn), softmpc.paper_ramp),
        "tip target, |u| <= 0.1, circle": (
            softmpc.NonlinearMPC(
                dyn,
                tip_target=target,
                u_min=-0.1,
                u_max=0.1,
                obstacles=[("circle", (0.04, 0.134), 0.006)],
            ),
            constant([0.0, 0.0]),
        ),
    }
    load = os.getloadavg()[0]
    for name, (controller, reference) in cases.items():
        timed = CpuTimed(controller)
        result = softmpc.simulate(dyn, timed, reference, t_final)
        wall = result.controller_time[1:] * 1e6
        cpu = np.array(timed.times[1:]) * 1e6
        print(
            f"step time, {name} (N = 20, 2 segments, {wall.size} steps, load average "
            f"{load:.1f} on {os.cpu_count()} cores): wall median {np.median(wall):.0f} µs, "
            f"p99 {np.percentile(wall, 99):.0f} µs; CPU median {np.median(cpu):.0f} µs, "
            f"p99 {np.percentile(cpu, 99):.0f} µs; fallbacks {controller.fallback_count}"
        )


def closed_loop(dyn: softmpc.CurvatureDynamics) -> None:
    """The drop-in on the paper's ramp (3 s) against AnalyticMPC; the lag plant."""
    for name, controller in (
        ("AnalyticMPC", softmpc.AnalyticMPC(dyn)),
        ("NonlinearMPC", softmpc.NonlinearMPC(dyn, dt=1e-3)),
        ("NonlinearMPC, h = 1 ms", softmpc.NonlinearMPC(dyn, dt=1e-3, interval=1e-3)),
        (
            "NonlinearMPC, h = 1 ms, w_rate = 1e-4, w_u = 1e-6",
            softmpc.NonlinearMPC(dyn, dt=1e-3, interval=1e-3, rate_weight=1e-4, effort_weight=1e-6),
        ),
    ):
        result = softmpc.simulate(dyn, controller, softmpc.paper_ramp, 3.0)
        error = result.q - result.q_ref
        tip = np.linalg.norm(result.tip - result.tip_ref, axis=1)
        print(
            f"ramp 3 s, {name}: RMS curvature error {np.sqrt(np.mean(error**2)):.4f} rad, "
            f"RMS tip error {np.sqrt(np.mean(tip**2)) * 1e3:.3f} mm (after 0.5 s "
            f"{np.sqrt(np.mean(tip[500:] ** 2)) * 1e3:.4f} mm), peak |τ| "
            f"{np.abs(result.tau).max():.3f} N·m"
        )
    plant = softmpc.Plant(dyn, softmpc.PressureLag(tau_up=0.02, tau_down=0.02))
    controller = softmpc.NonlinearMPC(plant)
    result = softmpc.simulate(plant, controller, softmpc.paper_ramp, 3.0)
    error = result.q - result.q_ref
    print(
        f"ramp 3 s, NonlinearMPC on PressureLag T = 20 ms: RMS curvature error "
        f"{np.sqrt(np.mean(error**2)):.4f} rad, last second "
        f"{np.sqrt(np.mean(error[-1000:] ** 2)):.2e} rad, peak pressure "
        f"{result.u.max() / 1e3:.1f} kPa, fallbacks {controller.fallback_count}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("discretisation", "step", "loop"))
    parser.add_argument("--t-final", type=float, default=3.0, help="of the step-time runs [s]")
    args = parser.parse_args(argv)
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    if args.only in (None, "discretisation"):
        discretisation(dyn)
    if args.only in (None, "step"):
        step_times(dyn, args.t_final)
    if args.only in (None, "loop"):
        closed_loop(dyn)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
