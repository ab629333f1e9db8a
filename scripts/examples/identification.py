r"""Identification: excite a "true" arm, fit its stiffness and damping, compare on held-out data.

The "true" arm is the paper's with its stiffness ×1.2 and its damping ×0.8. The paper's MPC
drives it through random steps (2 s, the training record) and a chirp (1.5 s, held out), and
the measured curvature gets Gaussian noise of σ = 1 mrad (:func:`softmpc.ident.excite.excite`,
what ``softmpc excite`` runs). :func:`softmpc.fit` then adjusts the stiffness and damping of
each segment of the nominal arm until its simulation under the recorded torques matches the
steps, and compares: the fitted arm simulated free-running under the chirp's torques against
the chirp's measured curvature (NRMSE: the RMS error over the measured curvature's standard
deviation). A perfect model leaves the noise, σ / std(q), the floor printed beside it. Both
records start at rest, which the fit is told (``initial_state="rest"``).

    python scripts/examples/identification.py
    python scripts/examples/identification.py --out ident/   # + the records, the fitted arm

The records written with ``--out`` are what ``softmpc fit`` reads; the same fit on the
command line, with its report (``ident/fit/report.html``):

    softmpc fit ident/steps.csv --validate ident/chirp.csv --fit stiffness,damping \
        --initial-state rest --out ident/fit
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import softmpc
from softmpc.ident.excite import excite
from softmpc.io.arm_file import save_arm

NOISE = 1e-3
"""σ of the noise on the measured curvature [rad]."""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=2.0, help="training record [s]")
    parser.add_argument("--out", type=Path, default=None, help="write records and arm here")
    args = parser.parse_args(argv)

    nominal = softmpc.PAPER_ARM
    truth = nominal.scaled(stiffness=1.2, damping=0.8)
    # fade_in: the reference leaves rest over 0.5 s, so the record starts at rest
    steps = excite(truth, "steps", args.t_final, noise=NOISE, seed=1, fade_in=0.5)
    chirp = excite(truth, "chirp", 1.5, noise=NOISE, seed=2, fade_in=0.5)

    result = softmpc.fit(
        steps, nominal, parameters=("stiffness", "damping"), validation=chirp, initial_state="rest"
    )

    print(
        f"paper's arm, stiffness x1.2 and damping x0.8: steps {args.t_final:g} s (fit), "
        f"chirp 1.5 s (held out), noise {NOISE:g} rad"
    )
    true_values = {
        f"{name}{i + 1}": getattr(segment, name)
        for name in ("stiffness", "damping")
        for i, segment in enumerate(truth.segments)
    }
    for label in result.labels:
        value, (low, high) = result.values[label], result.intervals[label]
        error = 100.0 * (value / true_values[label] - 1.0)
        print(
            f"{label}: truth {true_values[label]:.6g}, fitted {value:.6g}, 95 % interval "
            f"[{low:.6g}, {high:.6g}] {result.units[label]} ({error:+.2f} %)"
        )
    for name, key, record in (("training", "training", steps), ("held out", "validation", chirp)):
        nrmse, floor = result.nrmse[key], NOISE / record.q.std(axis=0)
        print(
            f"NRMSE {name}: {np.round(nrmse, 4).tolist()} (noise floor "
            f"{np.round(floor, 4).tolist()})"
        )
    print(f"{result.evaluations} evaluations, {result.elapsed:.1f} s; reliable: {result.reliable}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        steps.save_csv(args.out / "steps.csv")
        chirp.save_csv(args.out / "chirp.csv")
        arm_file = save_arm(
            result.arm,
            args.out / "fitted_arm.toml",
            header="The arm fitted by scripts/examples/identification.py (SI units).",
        )
        print(f"wrote {args.out / 'steps.csv'}, {args.out / 'chirp.csv'}, {arm_file}")


if __name__ == "__main__":
    main()
