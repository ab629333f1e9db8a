"""What the paper's analytic MPC does with Table III's arm: the numbers and figures of
docs/control.md (sections "How close to dead-beat" and "The stability quantity of eq. 48").

Run from the repository root:

    python scripts/tools/mpc_analysis.py            # prints the numbers, writes the figures

It uses only softmpc's public API. The closed-loop runs (ramp, MPC and PID) take about
half a minute.
"""

from __future__ import annotations

import argparse
import json
import timeit
import warnings
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy.linalg import expm
from scipy.optimize import fsolve

import softmpc

FIGURES = Path(__file__).resolve().parents[2] / "docs" / "figures"


def per_mode_problem(mpc: softmpc.AnalyticMPC, mass: float) -> dict[str, object]:
    """The scalar problem of one eigenmode of M (eigenvalue ``mass``).

    With weights diag(ψ) ⊗ I_n the MPC decouples along the eigenvectors of M: in a mode
    of inertia μ the prediction reads Δt²/μ · A (scalar), so G = Ψ_q Δt² A / μ is compared
    with Ψ_τ directly.
    """
    pred = mpc.prediction
    psi_q = np.diag(mpc.psi_q)[:: mpc.n]
    psi_tau = np.diag(mpc.psi_tau)[:: mpc.n]
    g = psi_q[:, None] * pred.coefficients * pred.dt**2 / mass
    return {
        "inertia": mass,
        "dt2_over_inertia": pred.dt**2 / mass,
        "singular_values_G": np.linalg.svd(g, compute_uv=False).tolist(),
        "psi_tau": psi_tau.tolist(),
    }


def one_step_ratio(mpc: softmpc.AnalyticMPC, q: np.ndarray) -> np.ndarray:
    """N = I − (Δt²/2) M⁻¹ k_mpc I_a: q(k+1|k) − q_d = −N e for a held error e (E = I_a e)."""
    mass, _ = mpc.model.mass_matrix_and_bias(q, np.zeros(mpc.n))
    k = mpc.gain(q, np.zeros(mpc.n))
    dt = mpc.dt
    result: np.ndarray = np.eye(mpc.n) - 0.5 * dt**2 * np.linalg.solve(
        mass, k @ mpc.prediction.position
    )
    return result


def closed_loop_equilibrium(mpc: softmpc.AnalyticMPC, q_d: np.ndarray) -> np.ndarray:
    """q where the MPC's τ at rest balances h(q, 0): the loop's equilibrium for q_d."""
    zero = np.zeros(mpc.n)

    def reference(t: float) -> np.ndarray:
        return q_d

    def residual(q: np.ndarray) -> np.ndarray:
        return mpc(0.0, q, zero, reference) - mpc.model.bias(q, zero)

    with warnings.catch_warnings():
        # fsolve warns when it stalls at round-off; the residual check below decides.
        warnings.filterwarnings("ignore", "The iteration is not making good progress")
        q_eq = np.asarray(fsolve(residual, q_d, xtol=1e-12))
    if np.abs(residual(q_eq)).max() > 1e-12:
        raise RuntimeError(f"equilibrium not found: residual {residual(q_eq)} N·m")
    return q_eq


def sampled_loop_matrix(
    mpc: softmpc.AnalyticMPC, plant: softmpc.CurvatureDynamics, q_eq: np.ndarray, q_d: np.ndarray
) -> np.ndarray:
    """The linearised sampled-data loop x(k+1) = F x(k) about (q_eq, 0), F = Φ + Γ K.

    Plant ẋ = A x + B δτ from central differences of ``forward``, discretised exactly for
    the zero-order hold ([Φ Γ] from expm); controller δτ = K x from central differences
    of the MPC law at the constant reference q_d.
    """
    n = plant.n
    zero = np.zeros(n)
    tau_eq = plant.bias(q_eq, zero)

    def reference(t: float) -> np.ndarray:
        return q_d

    def flow(x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return np.concatenate([x[n:], plant.forward(x[:n], x[n:], tau)])

    x_eq = np.concatenate([q_eq, zero])
    a_mat, b_mat, k_mat = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, n)), np.zeros((n, 2 * n))
    for j in range(2 * n):
        dx = np.zeros(2 * n)
        dx[j] = 1e-7
        a_mat[:, j] = (flow(x_eq + dx, tau_eq) - flow(x_eq - dx, tau_eq)) / 2e-7
        plus = mpc(0.0, (x_eq + dx)[:n], (x_eq + dx)[n:], reference)
        minus = mpc(0.0, (x_eq - dx)[:n], (x_eq - dx)[n:], reference)
        k_mat[:, j] = (plus - minus) / 2e-7
    for j in range(n):
        du = np.zeros(n)
        du[j] = 1e-6
        b_mat[:, j] = (flow(x_eq, tau_eq + du) - flow(x_eq, tau_eq - du)) / 2e-6
    aug = np.zeros((3 * n, 3 * n))
    aug[: 2 * n, : 2 * n], aug[: 2 * n, 2 * n :] = a_mat, b_mat
    exp = expm(aug * mpc.dt)
    result: np.ndarray = exp[: 2 * n, : 2 * n] + exp[: 2 * n, 2 * n :] @ k_mat
    return result


def eigenvalues_by_mode(loop: np.ndarray, modes: np.ndarray) -> list[list[complex]]:
    """The loop's eigenvalues grouped by the eigenmode of M their q-part lies along.

    Args:
        loop: F, shape (2n, 2n).
        modes: eigenvectors of M as columns, shape (n, n), ascending inertia.
    """
    n = modes.shape[0]
    values, vectors = np.linalg.eig(loop)
    groups: list[list[complex]] = [[] for _ in range(n)]
    for value, vector in zip(values, vectors.T, strict=True):
        groups[int(np.argmax(np.abs(modes.T @ vector[:n])))].append(complex(value))
    return groups


def weight_scan(
    dyn: softmpc.CurvatureDynamics, q_d: np.ndarray, scales: np.ndarray
) -> dict[str, np.ndarray]:
    """Ψ_τ = scale × (5, 0.1), Ψ_q as eq. (51), at rest at q_d.

    Returns, per scale: the one-step ratio per M-mode, the loop's spectral radius per
    M-mode, the equilibrium's tip offset [mm] and the eq. (48) eigenvalues [1/s].
    """
    mass, _ = dyn.mass_matrix_and_bias(q_d, np.zeros(dyn.n))
    _, modes = np.linalg.eigh(mass)
    ratio, radius, offset, eq48 = [], [], [], []
    for scale in scales:
        law = softmpc.AnalyticMPC(dyn, psi_tau=(5.0 * scale, 0.1 * scale))
        ratio.append(np.diag(modes.T @ one_step_ratio(law, q_d) @ modes))
        eq48.append(law.stability_eigenvalues(q_d, np.zeros(dyn.n)))
        q_eq = closed_loop_equilibrium(law, q_d)
        groups = eigenvalues_by_mode(sampled_loop_matrix(law, dyn, q_eq, q_d), modes)
        radius.append([max(abs(z) for z in group) for group in groups])
        tip = softmpc.tip_position(q_eq, dyn.arm) - softmpc.tip_position(q_d, dyn.arm)
        offset.append(np.linalg.norm(tip) * 1e3)
    return {
        "scale": scales,
        "one_step_ratio": np.array(ratio),
        "loop_radius": np.array(radius),
        "tip_offset_mm": np.array(offset),
        "eq48_eigenvalues": np.array(eq48),
    }


def scan_figure(scan: dict[str, np.ndarray], path: Path) -> None:
    fig = Figure(figsize=(7.0, 7.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    names = ("light mode of M", "heavy mode of M")
    for i, name in enumerate(names):
        axes[0].semilogx(scan["scale"], scan["one_step_ratio"][:, i], "o-", ms=3, label=name)
        axes[1].semilogx(scan["scale"], scan["loop_radius"][:, i], "o-", ms=3, label=name)
    axes[2].loglog(scan["scale"], scan["tip_offset_mm"], "o-", ms=3, color="k")
    for ax in axes:
        ax.axvline(1.0, color="0.6", ls=":", lw=1)
    axes[0].set_ylabel("one-step ratio")
    axes[0].set_title(r"predicted error left after one step, $q(k+1|k)-q_d$ over $e$")
    axes[1].set_ylabel("|eigenvalue|")
    axes[1].set_title("linearised sampled-data loop at the ramp's end (per 1 ms step)")
    axes[2].set_ylabel("tip offset [mm]")
    axes[2].set_title("steady-state tip offset of the loop's equilibrium")
    axes[2].set_xlabel(r"scale of $\Psi_\tau$ (1 = eq. (51): 5, 0.1)")
    axes[0].legend()
    fig.savefig(path, dpi=120)


def step_time(mpc: softmpc.AnalyticMPC, dyn: softmpc.CurvatureDynamics) -> dict[str, float]:
    """Median wall time [µs] of one MPC step and of the one model call inside it."""
    q, dq = np.array([0.2, 0.3]), np.array([0.1, -0.1])
    reference = softmpc.paper_ramp

    def median(fn: object, number: int = 2000) -> float:
        runs = timeit.repeat(fn, number=number, repeat=7)  # type: ignore[arg-type]
        return float(np.median(runs) / number * 1e6)

    return {
        "mpc_step_us": median(lambda: mpc(0.7, q, dq, reference)),
        "mass_matrix_and_bias_us": median(lambda: dyn.mass_matrix_and_bias(q, dq)),
    }


def stability_figure(result: softmpc.SimulationResult, eig: np.ndarray, path: Path) -> None:
    fig = Figure(figsize=(7.0, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for i in range(result.n):
        top.plot(result.t, result.q[:, i], label=f"q{i + 1} (MPC)")
        top.plot(result.t, result.q_ref[:, i], "--", color="0.4", lw=0.8)
    top.set_ylabel("bending angle [rad]")
    top.set_title("Ramp scenario (eq. 50), analytic MPC with the weights of eq. (51)")
    top.legend(loc="lower right")
    bottom.semilogy(result.t, eig[:, 0], label=r"$\lambda_{\min}$")
    bottom.semilogy(result.t, eig[:, -1], label=r"$\lambda_{\max}$")
    bottom.set_xlabel("t [s]")
    bottom.set_ylabel("eigenvalue [1/s]")
    bottom.set_title(r"eq. (48): eigenvalues of the symmetric part of $M^{-1} k_{mpc} I_b$")
    bottom.legend(loc="center right")
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figures", type=Path, default=FIGURES, help="output folder")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = parser.parse_args(argv)

    dyn = softmpc.CurvatureDynamics(softmpc.PAPER_ARM)
    mpc = softmpc.AnalyticMPC(dyn)
    report: dict[str, object] = {}
    q_final = softmpc.paper_ramp(3.0)

    # ---- how close to dead-beat ---------------------------------------------------------
    for label, q in (("q=0", np.zeros(2)), ("q=ramp end", q_final)):
        mass, _ = dyn.mass_matrix_and_bias(q, np.zeros(2))
        inertias, modes = np.linalg.eigh(mass)
        ratio = one_step_ratio(mpc, q)
        report[label] = {
            "M": mass.tolist(),
            "modes": [per_mode_problem(mpc, float(mu)) for mu in inertias],
            "mode_vectors": modes.T.tolist(),
            "one_step_ratio_eigenvalues": np.sort(np.linalg.eigvals(ratio).real).tolist(),
            "eq48_eigenvalues": mpc.stability_eigenvalues(q, np.zeros(2)).tolist(),
        }

    # ---- the sampled-data loop about the ramp's end ---------------------------------------
    q_eq = closed_loop_equilibrium(mpc, q_final)
    tip_offset = (
        softmpc.tip_position(q_eq, dyn.arm) - softmpc.tip_position(q_final, dyn.arm)
    ) * 1e3
    report["equilibrium"] = {
        "q_d": q_final.tolist(),
        "q_eq_minus_q_d_rad": (q_eq - q_final).tolist(),
        "tip_offset_mm": tip_offset.tolist(),
    }
    mass, _ = dyn.mass_matrix_and_bias(q_final, np.zeros(2))
    _, modes = np.linalg.eigh(mass)
    for label, scale in (("paper", 1.0), ("psi_tau x 1e-3", 1e-3)):
        law = softmpc.AnalyticMPC(dyn, psi_tau=(5.0 * scale, 0.1 * scale))
        loop = sampled_loop_matrix(law, dyn, closed_loop_equilibrium(law, q_final), q_final)
        groups = eigenvalues_by_mode(loop, modes)
        report[f"loop eigenvalues ({label})"] = {
            name: [[z.real, z.imag, abs(z)] for z in group]
            for name, group in zip(("light mode", "heavy mode"), groups, strict=True)
        }
    scan = weight_scan(dyn, q_final, np.logspace(-4, 1, 16))
    args.figures.mkdir(parents=True, exist_ok=True)
    scan_figure(scan, args.figures / "mpc_weight_scan.png")
    report["weight scan"] = {key: value.tolist() for key, value in scan.items()}

    # ---- the ramp run: first input, eq. (48) along it, final tip errors -------------------
    runs = {
        "MPC": softmpc.simulate(dyn, mpc, softmpc.paper_ramp, t_final=3.0),
        "PID": softmpc.simulate(dyn, softmpc.PID(), softmpc.paper_ramp, t_final=3.0),
    }
    ramp = runs["MPC"]
    eig48 = np.array(
        [mpc.stability_eigenvalues(q, dq) for q, dq in zip(ramp.q, ramp.dq, strict=True)]
    )
    stability_figure(ramp, eig48, args.figures / "stability_eq48.png")
    report["ramp"] = {
        "first_tau_Nm": {name: run.tau[0].tolist() for name, run in runs.items()},
        "first_tau_sine_Nm (MPC at rest, t = 0)": mpc(
            0.0, np.zeros(2), np.zeros(2), softmpc.paper_sine
        ).tolist(),
        "peak_abs_tau_Nm": {
            name: np.abs(run.tau).max(axis=0).tolist() for name, run in runs.items()
        },
        "steady_tau_Nm (h(q_d, 0))": dyn.bias(q_final, np.zeros(2)).tolist(),
        "final_tip_error_mm": {
            name: (np.abs(run.tip[-1] - run.tip_ref[-1]) * 1e3).tolist()
            for name, run in runs.items()
        },
        "eq48_min_over_run": float(eig48[:, 0].min()),
        "eq48_max_over_run": float(eig48[:, -1].max()),
        "mpc_controller_time_median_us": float(np.median(ramp.controller_time) * 1e6),
    }
    report["step_time"] = step_time(mpc, dyn)

    text = json.dumps(report, indent=2)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
