"""The paper's MPC in real time against a simulated device, as ``softmpc control`` runs it.

A :class:`~softmpc.realtime.SimulatedDevice` serves the paper's arm on 127.0.0.1 (a free
port, in a thread of this process) behind the UDP wire protocol of docs/hardware.md: it
advances the arm on the wall clock and sends a noisy sample of q every period. The
real-time runner (:func:`softmpc.realtime.control`) reads each sample, estimates q̇ with a
Kalman filter, predicts the state over the commands the device has not applied yet, calls
the paper's MPC and writes its command; a supervisor hands the command to a static hold
while the link does what the MPC does not tolerate, and a watchdog sends the safe command
and stops the run when the samples stop. The arm starts at rest at (0.1, 0.1) rad and the
reference is the paper's ramp, eq. (50), from its start (0.25 and 0.35 rad/s). The script
prints the events, the loop's statistics (as ``softmpc control`` does) and the final
curvature error, and closes the link and the device (nothing is left running). It exits 3,
as ``softmpc control`` does, when the watchdog stopped the run (a machine too busy to give
the loop its periods).

    python scripts/examples/realtime_loop.py
    python scripts/examples/realtime_loop.py --t-final 1 --rate 1000 --out run/   # + a log
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import softmpc
from softmpc.cli.control import WATCHDOG_EXIT
from softmpc.realtime import (
    ControlOptions,
    DelayPredictor,
    KalmanEstimator,
    RunLog,
    SimulatedDevice,
    SupervisorLimits,
    UdpDevice,
    command_limits,
    control,
    fallback_for,
    loop_tolerance,
)

NOISE = 1e-3
"""The device's measurement noise σ on q [rad], which the Kalman filter is told."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=0.3, help="duration [s]")
    parser.add_argument("--rate", type=float, default=500.0, help="control and device rate [Hz]")
    parser.add_argument("--out", type=Path, default=None, help="write the run's log here")
    args = parser.parse_args(argv)

    arm = softmpc.PAPER_ARM
    dyn = softmpc.CurvatureDynamics(arm)
    plant = softmpc.Plant(dyn)  # the ideal torque input: u = τ [N·m]
    dt = 1.0 / args.rate
    controller = softmpc.AnalyticMPC(dyn, dt=dt)  # the paper's weights, eq. (51)
    # the paper's ramp, eq. (50), from its start: (0.1, 0.1) rad, at 0.25 and 0.35 rad/s
    q0 = softmpc.paper_ramp(0.0)
    reference = softmpc.ramp(q0, q0 + np.array([0.25, 0.35]), t_start=0.0, t_end=1.0)

    safe, low, high = command_limits(plant)  # zero torque; the device's range
    predictor = DelayPredictor(plant, dt)
    tolerance = loop_tolerance(controller, plant, dt, reference)
    options = ControlOptions(
        n=plant.n,
        n_u=plant.n_u,
        t_final=args.t_final,
        rate=args.rate,
        safe_command=safe,
        command_min=low,
        command_max=high,
        supervisor=SupervisorLimits.for_loop(tolerance, predictor=True),
        sync=True,  # lock the loop's phase to the device's samples
    )
    log = None
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        log = RunLog(
            args.out / "run.csv", n=plant.n, n_u=plant.n_u, torque_input=True, measured_dq=False
        )

    with (
        SimulatedDevice(plant, rate=args.rate, noise=NOISE, q0=q0) as device,
        UdpDevice("127.0.0.1", device.port, n=plant.n, n_u=plant.n_u) as link,
    ):
        print(
            f"paper's arm, the paper's MPC at {args.rate:g} Hz against a simulated device on "
            f"127.0.0.1:{device.port}, {args.t_final:g} s"
        )
        result = control(
            link,
            controller,
            reference,
            options,
            estimator=KalmanEstimator.linearised(dyn, dt, noise=NOISE),
            predictor=predictor,
            fallback=fallback_for(plant),
            log=log,
        )
    for event in (*result.events, *device.events):
        print(f"event: {event}")
    print(json.dumps(result.statistics.summary(), indent=2))  # as `softmpc control` prints
    error = result.q_ref[-1] - result.q[-1]  # from the last (noisy) sample
    print(f"final curvature error [rad]: {np.round(error, 5).tolist()}")
    print(f"safe command confirmed by the device: {result.safe_confirmed}")
    if log is not None:
        print(f"wrote {log.path}")
    if result.stopped_by is not None:
        print(f"stopped: {result.stopped_by}")
        return WATCHDOG_EXIT
    return 0


if __name__ == "__main__":
    sys.exit(main())
