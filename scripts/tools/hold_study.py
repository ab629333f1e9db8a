"""The ``hold`` scenario, with numbers and figures for docs/contact.md ("Hold").

Two of the paper's fingers on a fixed palm squeeze a free 10 g cylinder between them under
the clipped paper MPC (|τ| <= 0.02 N·m), for one second, integrated by exprb43 (the
default) and by DP5. Run from the repository root:

    python scripts/tools/hold_study.py --figures docs/figures

prints a Markdown table and writes contact_hold.png (the cylinder's height and each
finger's squeeze) and contact_hold_replay.png (meshcat's picture of the replay at 0.5 s,
in headless Chromium, without the reference ghosts).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import softmpc
from softmpc.model.contact.scenes import hold_hand
from softmpc.studies.run import run_scenario

LIMIT = 0.02  # [N·m]


def _run(integrator: str, t_final: float) -> tuple[softmpc.SimulationResult, float]:
    start = time.perf_counter()
    result = run_scenario(
        "hold", "mpc", t_final=t_final, tau_min=-LIMIT, tau_max=LIMIT, integrator=integrator
    )
    return result, time.perf_counter() - start


def _row(name: str, result: softmpc.SimulationResult, wall: float) -> str:
    contacts = result.contacts
    assert contacts is not None
    assert contacts.objects is not None
    metrics = softmpc.compute_metrics(result)
    y = (contacts.objects[:, 0, 1] - contacts.objects[0, 0, 1]) * 1e3
    force = np.linalg.norm(contacts.force, axis=2)
    last = result.t >= result.t[-1] - 0.5
    drift = np.polyfit(result.t[last], y[last], 1)[0]
    asymmetry = float(np.abs(result.q[:, :2] - result.q[:, 2:]).max())
    return (
        f"| {name} | {y.min():.3f} | {y.max():.3f} | {y[-1]:.3f} | {drift:.3f} | "
        f"{force[-1, 1]:.4f} / {force[-1, 3]:.4f} | {metrics['contact_force_peak_n']:.3f} | "
        f"{metrics['penetration_max_mm']:.3f} | {asymmetry:.1e} | {wall:.0f} | "
        f"{result.t[-1] / wall:.4f} |"
    )


def _figure(result: softmpc.SimulationResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    contacts = result.contacts
    assert contacts is not None
    assert contacts.objects is not None
    y = (contacts.objects[:, 0, 1] - contacts.objects[0, 0, 1]) * 1e3
    force = np.linalg.norm(contacts.force, axis=2)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    axes[0].plot(result.t, y)
    axes[0].set(xlabel="t [s]", ylabel="cylinder height from its start [mm]")
    axes[1].plot(result.t, force[:, 1], label="finger 0, segment 2")
    axes[1].plot(result.t, force[:, 3], "--", label="finger 1, segment 2")
    axes[1].set(xlabel="t [s]", ylabel="contact force [N]")
    axes[1].legend()
    axes[2].plot(result.t, result.q[:, 0], label="q1 (both fingers)")
    axes[2].plot(result.t, result.q[:, 1], label="q2 (both fingers)")
    axes[2].plot(result.t, result.q_ref[:, 1], ":", label="reference")
    axes[2].set(xlabel="t [s]", ylabel="bending [rad]")
    axes[2].legend()
    fig.suptitle("hold: the clipped paper MPC (|τ| ≤ 0.02 N·m) squeezes a 10 g cylinder")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _screenshot(result: softmpc.SimulationResult, path: Path) -> None:
    from PIL import Image

    from softmpc.viz.browser import browser_frames
    from softmpc.viz.replay import replay_html

    page = replay_html(result, hold_hand(softmpc.PAPER_ARM), show_reference=False)
    (frame,) = browser_frames(page, np.array([0.5]), (800, 600))
    Image.fromarray(frame).save(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figures", type=Path, default=None)
    parser.add_argument("--t-final", type=float, default=1.0)
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    print(
        "| integrator | lowest [mm] | highest [mm] | final [mm] | drift, last 0.5 s [mm/s] | "
        "final squeeze [N] | peak Σ|f| [N] | deepest [mm] | max |q_0 − q_1| [rad] | "
        "wall [s] | × real time |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    runs = {}
    for integrator in ("exprb43", "dp5"):
        result, wall = _run(integrator, args.t_final)
        runs[integrator] = result
        print(_row(integrator, result, wall), flush=True)
    if args.figures is not None:
        args.figures.mkdir(parents=True, exist_ok=True)
        _figure(runs["exprb43"], args.figures / "contact_hold.png")
        _screenshot(runs["exprb43"], args.figures / "contact_hold_replay.png")
        print(f"wrote {args.figures / 'contact_hold.png'}, contact_hold_replay.png")


if __name__ == "__main__":
    main()
