"""The contacts in the plant, with numbers and a figure for docs/contact.md ("In the plant").

Through ``softmpc.simulate(..., environment=[...])``: the paper's arm driven by constant
torques into a frictionless plane against the constrained-equilibrium oracle of
tests/support/contact_statics.py, the arm released onto a wall (the energy balance), and
the ``wall`` and ``press`` scenarios with the paper's controllers (their contact metrics
and how fast they run, on each backend). Run from the repository root:

    python scripts/tools/contact_plant_study.py --figures docs/figures

prints Markdown tables and writes contact_scenarios.png.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import softmpc
from softmpc.model.contact.force import contact_potential
from softmpc.references import SCENARIOS, constant
from softmpc.studies.run import run_scenario

G = 9.81
LIMITS = {"wall": 0.05, "press": 0.1}
"""The scenarios' torque limits [N·m]: the paper's MPC unlimited presses a table with tens
of newtons (its tracking stiffness, not the contact, sets the force)."""


class HeldTorque:
    """An open-loop controller: the same torque every period [N·m]."""

    def __init__(self, tau: np.ndarray) -> None:
        self.tau = tau

    def reset(self) -> None:
        pass

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return self.tau.copy()


def statics() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "support"))
    from contact_statics import ArmData, constrained_equilibrium

    arm = softmpc.PAPER_ARM
    data = ArmData(arm.lengths, arm.masses, arm.stiffness, arm.segments[0].radius, G)
    cases = {
        "wall": ((0.07, 0.0), (-1.0, 0.0), (0.06, 0.04)),
        "slanted wall": ((0.09, 0.0), (-1.0, -0.4), (0.07, 0.05)),
    }
    print("\n## Statics through simulate: held torques into a frictionless plane, 0.6 s\n")
    print(
        "| case | settled q [rad] | oracle q | abs(Δq)/abs(q) | force [N] | oracle | Δf "
        "| largest rate at the end |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, (point, normal, tau) in cases.items():
        p, n, t = (np.array(v, dtype=float) for v in (point, normal, tau))
        n /= np.linalg.norm(n)
        oracle = constrained_equilibrium(t, data, p, n, np.zeros(2))
        plane = softmpc.Plane((*p, 0.0), (*n, 0.0), friction=0.0)
        result = softmpc.simulate(
            softmpc.CurvatureDynamics(arm), HeldTorque(t), constant((0.0, 0.0)), t_final=0.6,
            environment=[plane],
        )  # fmt: skip
        q = result.q[-1]
        force = float(result.contacts.total_force[-1])
        print(
            f"| {name} | {np.round(q, 4).tolist()} | {np.round(oracle.q, 4).tolist()} | "
            f"{np.linalg.norm(q - oracle.q) / np.linalg.norm(oracle.q) * 100:.2f} % | "
            f"{force:.4f} | {oracle.normal_force:.4f} | "
            f"{(force / oracle.normal_force - 1) * 100:+.2f} % | "
            f"{np.abs(result.dq[-1]).max():.1e} rad/s |"
        )


def energy() -> None:
    wall = softmpc.Plane((-0.0115, 0.0, 0.0), (1.0, 0.0, 0.0))
    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    result = softmpc.simulate(
        dyn, HeldTorque(np.zeros(2)), constant((0.0, 0.0)), t_final=0.2, q0=(0.9, 0.9),
        environment=[wall],
    )  # fmt: skip
    c = result.contacts
    stored = contact_potential(
        np.where(c.active, c.gap, 0.0), np.full(c.gap.shape, wall.stiffness)
    ).sum(axis=1)
    mechanical = np.array(
        [dyn.energy(q, v)["total"] for q, v in zip(result.q, result.dq, strict=True)]
    )
    total = mechanical + stored
    touching = np.flatnonzero(c.active.any(axis=1))
    print("\n## Energy through simulate: released at q = (0.9, 0.9) rad onto a wall, no input\n")
    print(
        f"touching from {result.t[touching[0]]:.3f} s to {result.t[touching[-1]]:.3f} s "
        f"({touching.size} samples of 1 ms), peak force {c.total_force.max():.4f} N; total "
        f"energy {total[0] * 1e3:.4f} mJ at 0 s, {total[-1] * 1e3:.4f} mJ at 0.2 s; its "
        f"largest rise between samples {np.diff(total).max():.2e} J"
    )


def scenarios(figures: Path | None) -> None:
    print("\n## The scenarios (paper's arm, torque limits as given)\n")
    print(
        "| scenario | controller | backend | τ limit [N·m] | first contact [s] | peak force [N] | "
        "final force [N] | deepest [mm] | wall time [s] | × real time |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    runs = {}
    for name, t_final in (("wall", 3.0), ("press", 2.0)):
        for controller in ("mpc", "pid"):
            for backend in ("compiled", "numpy"):
                if backend == "numpy" and controller == "pid":
                    continue  # the NumPy row is the twin's reference, once per scenario
                start = time.perf_counter()
                result = _run(name, controller, t_final, backend)
                elapsed = time.perf_counter() - start
                m = softmpc.compute_metrics(result)
                runs[(name, controller, backend)] = result
                print(
                    f"| {name} | {controller} | {backend} | {LIMITS[name]} | "
                    f"{m['first_contact_s']} | {m['contact_force_peak_n']:.4f} | "
                    f"{m['contact_force_final_n']:.4f} | {m['penetration_max_mm']:.3f} | "
                    f"{elapsed:.1f} | {t_final / elapsed:.2f} |"
                )
    for name in ("wall", "press"):
        a, b = runs[(name, "mpc", "compiled")], runs[(name, "mpc", "numpy")]
        force = np.abs(a.contacts.total_force - b.contacts.total_force).max()
        print(
            f"\n{name}, mpc: compiled against NumPy, largest |Δq| {np.abs(a.q - b.q).max():.2e} "
            f"rad, largest |Δ force| {force:.2e} N"
        )
    if figures is not None:
        _figure(runs, figures / "contact_scenarios.png")


def _run(name: str, controller: str, t_final: float, backend: str) -> softmpc.SimulationResult:
    if backend == "compiled":
        return run_scenario(
            name, controller, t_final=t_final, tau_min=-LIMITS[name], tau_max=LIMITS[name]
        )
    from softmpc.controllers import plant_controller

    arm = softmpc.PAPER_ARM
    plant = softmpc.Plant(softmpc.CurvatureDynamics(arm, backend="numpy"))
    spec = SCENARIOS[name]
    ctrl = plant_controller(controller, plant, dt=1e-3, tau_min=-LIMITS[name], tau_max=LIMITS[name])
    assert spec.environment is not None
    return softmpc.simulate(plant, ctrl, spec.reference, t_final, environment=spec.environment(arm))


def _figure(runs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex="col")
    for column, name in enumerate(("wall", "press")):
        top, bottom = axes[0, column], axes[1, column]
        for controller, style in (("mpc", "-"), ("pid", "--")):
            r = runs[(name, controller, "compiled")]
            for i in range(2):
                top.plot(r.t, r.q[:, i], style, color=f"C{i}", label=f"q{i + 1}, {controller}")
            bottom.plot(r.t, r.contacts.total_force, style, color="C3", label=controller)
        ref = runs[(name, "mpc", "compiled")]
        for i in range(2):
            top.plot(ref.t, ref.q_ref[:, i], ":", color=f"C{i}", label=f"q{i + 1} reference")
        top.set_title(f"{name} (τ limit {LIMITS[name]} N·m)")
        top.set_ylabel("q [rad]")
        top.legend(fontsize=7, ncol=2)
        top.grid(alpha=0.3)
        bottom.set_ylabel("contact force Σ|f| [N]")
        bottom.set_xlabel("t [s]")
        bottom.legend(fontsize=8)
        bottom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figures", type=Path, default=None, help="write the figure here")
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    statics()
    energy()
    scenarios(args.figures)
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
