"""A rigid robot carrying the soft finger: the Panda holds its pose, the finger tracks a ramp.

:class:`softmpc.HybridRobot` mounts the paper's two-segment finger 0.11 m out of the hand of
example-robot-data's Panda (9 joints: 7 and the gripper's two fingers), as one model with
one coordinate vector q = (q_rigid, q_soft). :class:`~softmpc.controllers.HybridController`
drives the rigid joints by computed torque on the robot's model (here: hold the Panda's
ready pose) and the finger by any softmpc controller, here the paper's MPC on the finger's
own dynamics under the gravity its base sees (:func:`softmpc.studies.hybrid.soft_model`).
The finger starts straight and tracks the paper's ramp, eq. (50) (0.1 rad, then a ramp from
0.5 s). The script prints the finger's final curvature and its error, the rigid joints'
largest drift and the finger's tip in the world frame.

    python scripts/examples/hybrid_robot.py
    python scripts/examples/hybrid_robot.py --t-final 1 --out hybrid/   # + the result NPZ
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import softmpc
from softmpc.controllers import HybridController
from softmpc.studies.hybrid import PANDA_PLACEMENT, PANDA_READY, soft_model


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=0.3, help="simulated time [s]")
    parser.add_argument("--out", type=Path, default=None, help="write the result NPZ here")
    args = parser.parse_args(argv)

    # the finger's base 0.11 m out of the hand, its straight axis along the hand's +z
    robot = softmpc.HybridRobot("panda", "panda_hand", softmpc.PAPER_ARM, PANDA_PLACEMENT)
    q_rigid = np.array(PANDA_READY)  # [rad] (joints 1-7), [m] (the gripper's fingers)
    q0 = np.r_[q_rigid, 0.0, 0.0]  # the finger straight

    def reference(t: float) -> np.ndarray:
        """Hold the Panda's pose; the finger tracks the paper's ramp, eq. (50)."""
        return np.concatenate((q_rigid, softmpc.paper_ramp(t)))

    finger = softmpc.AnalyticMPC(soft_model(robot, q0), dt=1e-3)  # the paper's weights
    controller = HybridController(robot, finger)
    result = softmpc.simulate(robot, controller, reference, args.t_final, q0=q0)

    soft = result.soft()  # the finger's part, as a result of an arm alone
    print(f"Panda + the paper's finger, {robot.n} coordinates, {args.t_final:g} s")
    print(f"finger final q [rad]: {np.round(soft.q[-1], 5).tolist()}")
    print(f"finger final error [rad]: {np.round(soft.q_ref[-1] - soft.q[-1], 6).tolist()}")
    drift = np.abs(result.q[:, : result.n_rigid] - q_rigid).max()
    print(f"rigid joints' largest drift from the pose: {drift:.3g}")
    print(f"final q: {result.q[-1].tolist()}")
    assert result.tip_world is not None  # a robot's result has its tip in the world
    print(f"final tip in the world [m]: {result.tip_world[-1].tolist()}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        print(f"wrote {result.save_npz(args.out / 'hybrid.npz')}")


if __name__ == "__main__":
    main()
