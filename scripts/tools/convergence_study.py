"""Convergence study of the plant's fixed physics step (the default of softmpc.simulate).

For each paper scenario (ramp eq. 50, sine eq. 52) and each controller (the paper's PID
and AnalyticMPC), the 3 s run at physics step h is compared with a run at h/4: the error
is the largest Euclidean distance between the two tip trajectories over the 1 ms samples.
The chosen step is the largest h (dividing 1 ms) whose error is below 1 µm everywhere.

Prints the table (markdown) and saves a log-log figure of tip error against h.
Uses only softmpc's public API. Run from the repository root:

    python scripts/tools/convergence_study.py --output docs/figures/convergence.png
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import softmpc
import softmpc.model.linearisation
import softmpc.sim.integrators.dp5

CONTROL_DT = 1e-3
TOLERANCE = 1e-6  # [m]
SUBDIVISIONS = (1, 2, 4, 5, 8, 10)  # h = 1 ms / m
REFINEMENT = 4
SCENARIOS = {"ramp": softmpc.paper_ramp, "sine": softmpc.paper_sine}
CONTROLLERS = ("PID", "MPC")


def make_controller(name: str, dyn: softmpc.CurvatureDynamics) -> softmpc.controllers.Controller:
    """The paper's controllers with their paper settings (Table II, eq. 51)."""
    if name == "PID":
        return softmpc.PID(dt=CONTROL_DT)
    return softmpc.AnalyticMPC(dyn, dt=CONTROL_DT)


def run(job: tuple[str, str, int, float]) -> tuple[str, str, int, np.ndarray | None, float]:
    """One simulation: (scenario, controller, m, t_final) -> tip trajectory (None if diverged)."""
    scenario, controller, m, t_final = job
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    start = time.perf_counter()
    try:
        result = softmpc.simulate(
            dyn,
            make_controller(controller, dyn),
            SCENARIOS[scenario],
            t_final=t_final,
            control_dt=CONTROL_DT,
            integrator="dp5",
            physics_dt=CONTROL_DT / m,
        )
    except softmpc.SimulationDiverged:
        return scenario, controller, m, None, time.perf_counter() - start
    return scenario, controller, m, result.tip, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--output", type=Path, default=Path("docs/figures/convergence.png"))
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS))
    args = parser.parse_args()

    needed = sorted({m for m in SUBDIVISIONS} | {m * REFINEMENT for m in SUBDIVISIONS})
    jobs = [(s, c, m, args.t_final) for s in SCENARIOS for c in args.controllers for m in needed]
    # Longest first, so the pool stays busy.
    jobs.sort(key=lambda job: -job[2])
    tips: dict[tuple[str, str, int], np.ndarray | None] = {}
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for scenario, controller, m, tip, seconds in pool.map(run, jobs):
            tips[scenario, controller, m] = tip
            state = "diverged" if tip is None else "ok"
            print(f"# {scenario:4s} {controller:3s} h = 1/{m} ms: {state} in {seconds:.1f} s")

    columns = [(s, c) for s in SCENARIOS for c in args.controllers]
    errors: dict[tuple[str, str, int], float] = {}
    worst_time: dict[tuple[str, str, int], float] = {}
    header = "| physics_dt [ms] | " + " | ".join(f"{s} {c} [µm]" for s, c in columns) + " |"
    print()
    print(header)
    print("|" + "---|" * (len(columns) + 1))
    for m in SUBDIVISIONS:
        cells = []
        for s, c in columns:
            coarse, fine = tips[s, c, m], tips[s, c, m * REFINEMENT]
            if coarse is None or fine is None:
                errors[s, c, m] = float("inf")
                cells.append("diverged")
            else:
                distance = np.linalg.norm(coarse - fine, axis=1)
                errors[s, c, m] = float(np.max(distance))
                worst_time[s, c, m] = int(np.argmax(distance)) * CONTROL_DT
                cells.append(f"{errors[s, c, m] * 1e6:.3g}")
        print(f"| 1/{m} = {1.0 / m:.4g} | " + " | ".join(cells) + " |")
    print()
    print("time of the largest distance [s]:")
    for m in SUBDIVISIONS:
        cells = [
            f"{worst_time[s, c, m]:.3f}" if (s, c, m) in worst_time else "-" for s, c in columns
        ]
        print(f"| 1/{m} | " + " | ".join(cells) + " |")
    passing = [m for m in SUBDIVISIONS if all(errors[s, c, m] < TOLERANCE for s, c in columns)]
    chosen = min(passing) if passing else None
    print()
    if chosen is None:
        print("no step in the list meets the 1 µm criterion")
    else:
        print(f"largest step within {TOLERANCE * 1e6:g} µm of h/{REFINEMENT}: 1/{chosen} ms")
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    q0 = np.zeros(dyn.n)
    print(
        f"plant at q = 0: fastest time constant "
        f"{softmpc.model.linearisation.fastest_time_constant(dyn, q0):.4g} s, "
        f"largest stable DP5 step {softmpc.sim.integrators.dp5.max_stable_step(dyn, q0):.4g} s"
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    steps_ms = np.array([1.0 / m for m in SUBDIVISIONS])
    for s, c in columns:
        err = np.array([errors[s, c, m] for m in SUBDIVISIONS])
        ok = np.isfinite(err)
        ax.loglog(steps_ms[ok], err[ok] * 1e6, "o-", label=f"{s}, {c}")
    ax.loglog(steps_ms, 1.0 * (steps_ms / 0.1) ** 5, "k:", label="slope 5")
    ax.axhline(TOLERANCE * 1e6, color="r", ls="--", label="1 µm")
    stable = softmpc.sim.integrators.dp5.max_stable_step(dyn, q0) * 1e3
    ax.axvline(stable, color="grey", ls="-.", label=f"DP5 stability limit at q=0 ({stable:.2f} ms)")
    ax.set_xlabel("physics step h [ms]")
    ax.set_ylabel(f"max tip distance to h/{REFINEMENT} run [µm]")
    ax.set_title(
        "Plant step convergence (3 s paper scenarios)"
        if args.t_final == 3.0
        else f"Plant step convergence ({args.t_final:g} s)"
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=120)
    print(f"saved {args.output}")


if __name__ == "__main__":
    main()
