"""A user-written controller in the loop: PD plus gravity and elastic compensation.

Any object with ``controller(t, q, dq, reference) -> tau`` and ``reset()`` is a softmpc
controller (the protocol in softmpc/controllers/base.py); ``last_objective`` is
optional. This one computes

    τ = K_p (q_d − q) − K_d q̇ + g(q) + K q

with the model's gravity torque g(q) (``CurvatureDynamics.gravity``) and the arm's
stiffness K, so with a constant reference the arm settles with zero error (the PID's
integrator is not needed). It runs on the paper's arm with the paper's ramp, eq. (50),
and is compared with the paper's PID.

    python scripts/examples/custom_controller.py
    python scripts/examples/custom_controller.py --t-final 0.3
"""

from __future__ import annotations

import argparse

import numpy as np
import numpy.typing as npt

import softmpc
from softmpc.controllers import Controller, Reference


class PDGravityCompensation:
    """PD on the curvature error plus model-based gravity and elastic compensation.

    Args:
        dyn: the model whose g(q) and K are compensated.
        kp: proportional gain [N·m/rad], scalar or shape (n,).
        kd: derivative gain on q̇ [N·m·s/rad]; keep kd·Δt/λ_min(M) well below 2, or the
            sampled derivative action destabilises the arm's light tip mode.
        dt: control period [s].
    """

    last_objective: float | None = None  # it minimises nothing

    def __init__(
        self, dyn: softmpc.CurvatureDynamics, kp: npt.ArrayLike, kd: npt.ArrayLike, dt: float
    ) -> None:
        self.dyn = dyn
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (dyn.n,))
        self.kd = np.broadcast_to(np.asarray(kd, dtype=float), (dyn.n,))
        self.dt = dt
        self.stiffness = dyn.arm.stiffness

    def reset(self) -> None:
        """Nothing to clear: the law has no internal state."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Reference) -> np.ndarray:
        q_d = np.asarray(reference(t), dtype=float)
        result: np.ndarray = (
            self.kp * (q_d - q) - self.kd * dq + self.dyn.gravity(q) + self.stiffness * q
        )
        return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=2.0, help="simulated time [s]")
    args = parser.parse_args(argv)

    arm = softmpc.PAPER_ARM
    dyn = softmpc.CurvatureDynamics(arm)
    mine = PDGravityCompensation(dyn, kp=2.0, kd=2e-4, dt=1e-3)
    assert isinstance(mine, Controller)  # the structural protocol, checked at runtime
    runs = {
        "PD + gravity compensation": mine,
        "PID (paper)": softmpc.PID(dt=1e-3),  # Table II's gains are the defaults
    }
    print(f"paper's arm, ramp reference eq. (50), {args.t_final:g} s")
    for name, controller in runs.items():
        result = softmpc.simulate(dyn, controller, softmpc.paper_ramp, t_final=args.t_final)
        m = softmpc.compute_metrics(result)
        err = ", ".join(f"{e:.2e}" for e in m["curvature_error_final_rad"])
        tip = ", ".join(f"{e:.3f}" for e in m["tip_error_final_mm"])
        print(f"{name:>27}: final curvature error [{err}] rad, final tip error [{tip}] mm")


if __name__ == "__main__":
    main()
