"""The figures of docs/viscoelasticity.md: the hysteresis loop and creep of a viscoelastic arm.

The paper's arm with a standard-linear-solid branch per segment (stiffness 0.6 × the
segment's spring, time constant 1 s), beside the elastic arm, under the ideal torque:

1. a quasi-static up-and-down torque sweep (a triangle 0 → peak → 0 on both segments,
   period 8 s, two cycles): the (τ, q) loop of the last cycle and the work it encloses,
   ∮ τ dq per segment [J];
2. creep: the torque stepped and held for 6 s, the curvature against the elastic arm's.

    python scripts/tools/viscoelastic_study.py [--figure-dir docs/figures]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from softmpc.analysis.viscoelastic import creep, hysteresis_sweep
from softmpc.model.arm import PAPER_ARM, Segment, SoftArm

BRANCH_SHARE, TIME_CONSTANT = 0.6, 1.0
PEAK = np.array([0.02, 0.01])  # [N·m]


def viscoelastic_arm() -> SoftArm:
    """The paper's arm with one SLS branch per segment."""
    return SoftArm(
        segments=tuple(
            Segment(
                s.length,
                s.mass,
                s.stiffness,
                s.damping,
                viscoelastic=((BRANCH_SHARE * s.stiffness, TIME_CONSTANT),),
            )
            for s in PAPER_ARM.segments
        ),
        gravity=PAPER_ARM.gravity,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figure-dir", default=None, help="write the two PNG figures here")
    args = parser.parse_args()
    arms = {"viscoelastic": viscoelastic_arm(), "elastic": PAPER_ARM}
    sweeps = {name: hysteresis_sweep(arm, PEAK, period=8.0, cycles=2) for name, arm in arms.items()}
    for name, sweep in sweeps.items():
        work = ", ".join(f"q{i + 1} {1e3 * w:.4f} mJ" for i, w in enumerate(sweep.loop_work))
        print(f"hysteresis, {name}: loop work per cycle {work}")
    runs = {name: creep(arm, PEAK, t_final=6.0) for name, arm in arms.items()}
    for name, run in runs.items():
        at = {s: run.q[round(s / 1e-3)] for s in (0.5, 2.0, 6.0)}
        text = "; ".join(f"t = {s:g} s: " + ", ".join(f"{v:.4f}" for v in q) for s, q in at.items())
        print(f"creep, {name}: q [rad] {text}")
    if args.figure_dir is None:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.figure_dir)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for i, ax in enumerate(axes):
        for name, sweep in sweeps.items():
            cycle = sweep.last_cycle
            ax.plot(sweep.run.q[cycle, i], 1e3 * sweep.command[cycle, i], label=name)
        ax.set_xlabel(f"q{i + 1} [rad]")
        ax.set_ylabel(f"τ{i + 1} [mN·m]")
        ax.set_title(f"segment {i + 1}: torque swept up and down (8 s)")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "viscoelastic_hysteresis.png", dpi=110)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for i, ax in enumerate(axes):
        for name, run in runs.items():
            ax.plot(run.t, run.q[:, i], label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"q{i + 1} [rad]")
        ax.set_title(f"segment {i + 1}: creep under a held torque")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "viscoelastic_creep.png", dpi=110)
    print(f"wrote {out / 'viscoelastic_hysteresis.png'} and {out / 'viscoelastic_creep.png'}")


if __name__ == "__main__":
    main()
