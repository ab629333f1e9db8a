"""A three-segment arm built in Python, driven by PID or MPC, with its metrics printed.

The arm is not the paper's: three shorter segments, lighter towards the tip. The
reference holds straight, ramps every segment to 0.3 rad, then holds. Everything used here is
softmpc's public API.

    python scripts/examples/custom_arm.py                    # MPC, 1 s
    python scripts/examples/custom_arm.py --controller pid --t-final 0.2
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import softmpc


def build_arm() -> softmpc.SoftArm:
    """Three segments, SI units (the same arm as models/three_segment_arm.toml)."""
    return softmpc.SoftArm(
        segments=(
            softmpc.Segment(length=0.060, mass=0.020, stiffness=0.080, damping=0.0030),
            softmpc.Segment(length=0.050, mass=0.015, stiffness=0.060, damping=0.0025),
            softmpc.Segment(length=0.040, mass=0.010, stiffness=0.040, damping=0.0020),
        ),
        gravity=(0.0, -9.81, 0.0),
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", choices=("mpc", "pid"), default="mpc")
    parser.add_argument("--t-final", type=float, default=1.0, help="simulated time [s]")
    args = parser.parse_args(argv)

    arm = build_arm()
    dyn = softmpc.CurvatureDynamics(arm)
    q_final = np.full(arm.n_segments, 0.3)  # [rad]
    # Ramp from straight to q_final between 0.1 s and 0.6 s, then hold.
    reference = softmpc.ramp(np.zeros(arm.n_segments), q_final, t_start=0.1, t_end=0.6)
    if args.controller == "mpc":
        controller = softmpc.AnalyticMPC(dyn, dt=1e-3)  # the paper's weights, eq. (51)
    else:
        controller = softmpc.PID(dt=1e-3)  # the paper's gains, Table II

    result = softmpc.simulate(dyn, controller, reference, t_final=args.t_final)
    metrics = softmpc.compute_metrics(result)
    print(f"{arm.n_segments}-segment arm, {args.controller}, {args.t_final:g} s")
    print(f"final q [rad]: {np.round(result.q[-1], 4).tolist()}")
    print(f"final tip [mm]: {np.round(result.tip[-1] * 1e3, 3).tolist()}")
    keys = ("tip_error_final_mm", "curvature_error_final_rad", "curvature_error_rms_rad")
    print(json.dumps({k: metrics[k] for k in (*keys, "tau_max_abs")}, indent=2))


if __name__ == "__main__":
    main()
