"""The measured tables of docs/identification.md: seeded fits of a scaled paper arm.

Three studies (``--study``):

- ``recovery`` (the default): each repeat draws the stiffness, damping and mass factors
  uniformly in [0.7, 1.4] (one factor each, applied to both segments), generates 10 s of
  steps (or ``--signal``) at 1 kHz with σ = 1e-3 rad (``softmpc.ident.excite.excite``),
  fits the six per-segment parameters from the nominal arm (``softmpc.fit`` with its
  defaults: the last 30 % held out) and records the relative errors, whether each true
  value lies in its 95 % interval, and the wall time.
- ``step``: issue 23's case, a record that starts with a step: the paper's arm with
  stiffness × 1.25, damping × 0.8, mass × 1.15 under the paper's PID (kp 4, ki 1, kd 0)
  around a multisine reference that starts at 0.25 rad while the arm starts straight and
  at rest, 10 s at 1 kHz, σ = 1e-3 rad; the six parameters fitted from the nominal arm
  with each ``--initial-state`` mode, and the true arm's own replay of the record.
- ``step-repeats``: ``--repeats`` such records (factors drawn per seed in [0.8, 1.25],
  ``--t-final`` long), each fitted with ``--initial-state`` (default estimate): the
  coverage of the 95 % intervals and the consistency check's ratio.
- ``consistency``: the consistency check on a right model and a wrong one (a missing
  mass), 2 s of steps.

    python scripts/tools/identification_study.py --repeats 10 [--signal chirp] [--workers 2]
    python scripts/tools/identification_study.py --study step
    python scripts/tools/identification_study.py --study step-repeats --repeats 12 --t-final 3
    python scripts/tools/identification_study.py --study consistency
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings

import numpy as np

import softmpc
from softmpc.errors import SoftMPCWarning
from softmpc.ident import Record
from softmpc.ident.excite import excite

NAMES = ("stiffness", "damping", "mass")


def truth(arm: softmpc.SoftArm) -> dict[str, float]:
    """label -> true value of the six per-segment parameters."""
    return {f"{k}{i + 1}": getattr(s, k) for k in NAMES for i, s in enumerate(arm.segments)}


def scored(
    true: softmpc.SoftArm, result: softmpc.FitResult
) -> tuple[dict[str, float], dict[str, bool], str]:
    """(relative error per parameter, whether its 95 % interval holds the truth, the
    parameter of the largest error)."""
    values = truth(true)
    errors = {k: result.values[k] / v - 1.0 for k, v in values.items()}
    inside = {k: bool(lo <= values[k] <= hi) for k, (lo, hi) in result.intervals.items()}
    return errors, inside, max(errors, key=lambda k: abs(errors[k]))


def step_record(arm: softmpc.SoftArm, t_final: float, seed: int, noise: float = 1e-3) -> Record:
    """The paper's PID around a multisine starting at 0.25 rad, the arm at rest: a record
    that starts with a step, as the CSV ``t,q1,q2,tau1,tau2`` holds it (no rates)."""
    run = excite(
        arm,
        "multisine",
        t_final,
        noise=noise,
        seed=seed,
        controller="pid",
        offset=0.25,
        amplitude=0.2,
        fade_in=0.0,
    )
    return Record(run.t, run.q, run.tau, source="step.csv")


def recovery(args: argparse.Namespace) -> list[dict[str, object]]:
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
        errors, inside, worst = scored(true, result)
        rows.append(
            {"seed": seed, "factors": factors, "errors": errors, "inside": inside, "time": elapsed}
        )
        shown = ", ".join(f"{factors[k]:.3f}" for k in NAMES)
        print(
            f"| {seed} | {shown} | {100 * errors[worst]:+.2f} % ({worst}) | "
            f"{sum(inside.values())}/6 | {elapsed:.1f} |",
            flush=True,
        )
    covered = sum(sum(r["inside"].values()) for r in rows)  # type: ignore[attr-defined]
    total = 6 * len(rows)
    times = [float(r["time"]) for r in rows]  # type: ignore[arg-type]
    within = all(abs(e) < 0.05 for r in rows for e in r["errors"].values())  # type: ignore[attr-defined]
    print(
        f"\nevery parameter within 5 %: {within}; "
        f"true value in its 95 % interval: {covered}/{total} ({100 * covered / total:.0f} %); "
        f"fit time median {np.median(times):.1f} s, max {max(times):.1f} s"
    )
    return rows


def step(args: argparse.Namespace) -> list[dict[str, object]]:
    from softmpc.ident.data import as_records
    from softmpc.ident.initial_state import InitialState
    from softmpc.ident.replay import replay_plant, simulate_record

    true = softmpc.PAPER_ARM.scaled(stiffness=1.25, damping=0.8, mass=1.15)
    data = step_record(true, args.t_final, seed=0)
    (record,) = as_records(data, softmpc.PAPER_ARM)
    exact = InitialState(np.zeros(2), np.zeros(2), np.zeros(0))
    q = simulate_record(replay_plant(true), record, np.zeros(2), 0.0, exact)
    r = q - record.q
    print(
        f"the true arm's replay from rest: RMS {1e3 * np.sqrt(np.mean(r**2)):.3f} mrad; "
        f"first 0.2 s {1e3 * np.sqrt(np.mean(r[:200] ** 2)):.3f} mrad"
    )
    values = truth(true)
    rows = []
    curves: dict[str, object] = {}
    print(f"load average {os.getloadavg()[0]:.2f}")
    print(
        "| initial state | "
        + " | ".join(values)
        + " | truth in 95 % interval | RMS residual | consistency ratio | warnings | fit time |"
    )
    print("|---|" + "---:|" * (len(values) + 5))
    for mode in args.modes.split(","):
        start = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = softmpc.fit(data, softmpc.PAPER_ARM, NAMES, initial_state=mode)
        elapsed = time.perf_counter() - start
        cells = []
        inside = 0
        for k, v in values.items():
            lo, hi = result.intervals[k]
            inside += lo <= v <= hi
            z = (result.values[k] - v) / result.stderr[k]
            cells.append(f"{100 * (result.values[k] / v - 1):+.2f} % ({z:+.1f} σ)")
        assert result.consistency is not None
        kinds = sorted({w.category.__name__ for w in caught})
        print(
            f"| {mode} | "
            + " | ".join(cells)
            + f" | {inside}/6 | {1e3 * result.rms_residual:.3f} mrad | "
            f"{result.consistency.ratio:.2f} | {', '.join(kinds) or 'none'} | {elapsed:.1f} s |",
            flush=True,
        )
        rows.append({"mode": mode, "result": result.to_dict(), "time": elapsed})
        curves[mode] = result.curves[0]
    if args.figure:
        _step_figure(curves, args.figure)
        print(f"wrote {args.figure}")
    return rows


def _step_figure(curves: dict[str, object], path: str) -> None:
    """The residual of each mode's fitted model over the record's first second and over
    the whole record (mrad)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 2.4 * len(curves)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(curves), 2, squeeze=False, sharey="row")
    for row, (mode, curve) in enumerate(curves.items()):
        t = curve.t - curve.t[0]  # type: ignore[attr-defined]
        r = 1e3 * (curve.q_model - curve.q_measured)  # type: ignore[attr-defined]
        for col, span in enumerate((t <= 1.0, slice(None))):
            ax = axes[row, col]
            for i in range(r.shape[1]):
                ax.plot(t[span], r[span, i], lw=0.6, label=f"q{i + 1}")
            ax.set_ylabel(f"{mode}: residual [mrad]" if col == 0 else "")
            ax.axhline(0.0, color="0.5", lw=0.5)
        axes[row, 0].legend(loc="upper right", fontsize=7)
    axes[0, 0].set_title("first second")
    axes[0, 1].set_title("whole record (the last 30 % held out)")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.savefig(path, dpi=110)


def step_repeats(args: argparse.Namespace) -> list[dict[str, object]]:
    rows = []
    print(f"load average {os.getloadavg()[0]:.2f}")
    print("| seed | factors (K, D, m) | worst error | in 95 % interval | ratio | fit time [s] |")
    print("|---:|---|---:|---:|---:|---:|")
    for seed in range(1, args.repeats + 1):
        factors = dict(zip(NAMES, np.random.default_rng(seed).uniform(0.8, 1.25, 3), strict=True))
        true = softmpc.PAPER_ARM.scaled(**factors)
        data = step_record(true, args.t_final, seed=seed)
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SoftMPCWarning)
            result = softmpc.fit(
                data, softmpc.PAPER_ARM, NAMES, validation=0.0, initial_state=args.modes
            )
        elapsed = time.perf_counter() - start
        errors, inside, worst = scored(true, result)
        assert result.consistency is not None
        ratio = result.consistency.ratio
        rows.append(
            {"seed": seed, "errors": errors, "inside": inside, "ratio": ratio, "time": elapsed}
        )
        shown = ", ".join(f"{factors[k]:.3f}" for k in NAMES)
        print(
            f"| {seed} | {shown} | {100 * errors[worst]:+.2f} % ({worst}) | "
            f"{sum(inside.values())}/6 | {ratio:.3f} | {elapsed:.1f} |",
            flush=True,
        )
    covered = sum(sum(r["inside"].values()) for r in rows)  # type: ignore[attr-defined]
    total = 6 * len(rows)
    print(
        f"\ntrue value in its 95 % interval: {covered}/{total} ({100 * covered / total:.0f} %); "
        f"consistency ratio max {max(float(r['ratio']) for r in rows):.3f}"  # type: ignore[arg-type]
    )
    return rows


def consistency(args: argparse.Namespace) -> list[dict[str, object]]:
    """The consistency check on a right and a wrong model: 2 s of steps from the paper's
    arm with stiffness × 1.2, damping × 0.9, mass × 1.1, fitted for stiffness and damping
    with the true masses, and with the masses 30 % low (a missing mass)."""
    true = softmpc.PAPER_ARM.scaled(stiffness=1.2, damping=0.9, mass=1.1)
    data = excite(true, "steps", args.t_final, seed=4)
    rows = []
    print(f"load average {os.getloadavg()[0]:.2f}")
    print("| model | noise σ̂ [mrad] | residual RMS [mrad] | ratio (limit) | verdict |")
    print("|---|---|---|---|---|")
    for name, mass in (("true masses", 1.1), ("masses 30 % low", 0.77)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SoftMPCWarning)
            result = softmpc.fit(data, softmpc.PAPER_ARM.scaled(mass=mass), NAMES[:2])
        check = result.consistency
        assert check is not None
        verdict = "consistent" if check.reliable else f"{len(check.notes)} warning(s)"
        print(
            f"| {name} | {', '.join(f'{1e3 * v:.3f}' for v in check.noise)} | "
            f"{', '.join(f'{1e3 * v:.3f}' for v in check.rms)} | {check.ratio:.2f} "
            f"({check.limit:.2f}) | {verdict} |"
        )
        for w in caught:
            print(f"    {w.category.__name__}: {w.message}")
        rows.append({"model": name, "consistency": check.to_dict()})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--study", default="recovery", choices=("recovery", "step", "step-repeats", "consistency")
    )
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--t-final", type=float, default=10.0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--signal", default="steps", choices=("steps", "chirp", "multisine"))
    parser.add_argument(
        "--modes",
        default=None,
        help="initial-state modes: step: comma-separated (default estimate,rest,data); "
        "step-repeats: one (default estimate)",
    )
    parser.add_argument("--json", default=None, help="also write the rows to this file")
    parser.add_argument("--figure", default=None, help="step: the residuals of each mode (PNG)")
    args = parser.parse_args()
    if args.modes is None:
        args.modes = "estimate,rest,data" if args.study == "step" else "estimate"
    studies = {
        "recovery": recovery,
        "step": step,
        "step-repeats": step_repeats,
        "consistency": consistency,
    }
    if args.study == "consistency" and args.t_final == 10.0:
        args.t_final = 2.0
    rows = studies[args.study](args)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=2, default=float)


if __name__ == "__main__":
    main()
