"""The recovery table of docs/identification.md: seeded fits of the scaled paper arm.

Each repeat draws the stiffness, damping and mass factors uniformly in [0.7, 1.4] (one
factor each, applied to both segments), generates 10 s of steps (or ``--signal``) at 1 kHz
with σ = 1e-3 rad
(``softmpc.ident.excite.excite``), fits the six per-segment parameters from the nominal arm
(``softmpc.fit`` with its defaults: the last 30 % held out) and records the relative
errors, whether each true value lies in its 95 % interval, and the wall time.

    python scripts/tools/identification_study.py --repeats 10 [--signal chirp] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import softmpc
from softmpc.ident.excite import excite

NAMES = ("stiffness", "damping", "mass")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--t-final", type=float, default=10.0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--signal", default="steps", choices=("steps", "chirp", "multisine"))
    parser.add_argument("--json", default=None, help="also write the rows to this file")
    args = parser.parse_args()
    rows = []
    print("| seed | factors (K, D, m) | worst error | in 95 % interval | fit time [s] |")
    print("|---:|---|---:|---:|---:|")
    for seed in range(1, args.repeats + 1):
        factors = dict(zip(NAMES, np.random.default_rng(seed).uniform(0.7, 1.4, 3), strict=True))
        true = softmpc.PAPER_ARM.scaled(**factors)
        data = excite(true, args.signal, args.t_final, noise=1e-3, seed=seed)
        start = time.perf_counter()
        result = softmpc.fit(data, softmpc.PAPER_ARM, NAMES, workers=args.workers)
        elapsed = time.perf_counter() - start
        truth = {f"{k}{i + 1}": getattr(s, k) for k in NAMES for i, s in enumerate(true.segments)}
        errors = {k: result.values[k] / v - 1.0 for k, v in truth.items()}
        inside = {k: bool(lo <= truth[k] <= hi) for k, (lo, hi) in result.intervals.items()}
        worst = max(errors, key=lambda k: abs(errors[k]))
        rows.append(
            {"seed": seed, "factors": factors, "errors": errors, "inside": inside, "time": elapsed}
        )
        shown = ", ".join(f"{factors[k]:.3f}" for k in NAMES)
        print(
            f"| {seed} | {shown} | {100 * errors[worst]:+.2f} % ({worst}) | "
            f"{sum(inside.values())}/6 | {elapsed:.1f} |",
            flush=True,
        )
    covered = sum(sum(r["inside"].values()) for r in rows)
    total = 6 * len(rows)
    times = [r["time"] for r in rows]
    within = all(abs(e) < 0.05 for r in rows for e in r["errors"].values())
    print(
        f"\nevery parameter within 5 %: {within}; "
        f"true value in its 95 % interval: {covered}/{total} ({100 * covered / total:.0f} %); "
        f"fit time median {np.median(times):.1f} s, max {max(times):.1f} s"
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
