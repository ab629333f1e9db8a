"""The ``softmpc`` command: a thin layer over the library.

Each subcommand is three things, so adding one touches nothing else:

* ``add_<name>_parser(subparsers)``: builds the subcommand's parser with
  :func:`add_command_parser` (which adds the common ``--arm`` and ``--debug`` options);
* ``_run_<name>(args) -> int``: does the work and returns the exit code;
* one entry ``"<name>": (add_<name>_parser, _run_<name>)`` in :data:`COMMANDS`.

Exit codes: 0 success; 2 bad usage or bad input (every argparse error and every
:class:`softmpc.SoftMPCError` becomes one line on stderr, no traceback); 1 anything else
(one line and a hint to use ``--debug``, which shows the traceback); 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from softmpc.errors import OutputExistsError, SoftMPCError
from softmpc.model.arm import PAPER_ARM, SoftArm

__all__ = ["COMMANDS", "add_command_parser", "get_argument_parser", "main"]

PROG = "softmpc"

Subparsers = Any  # argparse's _SubParsersAction is private; this is what add_parser is called on
AddParser = Callable[[Subparsers], argparse.ArgumentParser]
RunCommand = Callable[[argparse.Namespace], int]


class UsageError(Exception):
    """A command-line usage error (raised by the parser instead of exiting)."""


class _ArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are exceptions, so main() prints one line."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: error: {message}")


def _common_options() -> argparse.ArgumentParser:
    # default=SUPPRESS: a subcommand's option must not overwrite the same option given
    # before the subcommand (softmpc --debug info == softmpc info --debug).
    common = _ArgumentParser(add_help=False)
    common.add_argument(
        "--arm",
        type=Path,
        metavar="FILE",
        default=argparse.SUPPRESS,
        help="the arm as a TOML file (default: the paper's Table III arm)",
    )
    common.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help="show the full traceback on errors",
    )
    return common


def add_command_parser(
    subparsers: Subparsers, name: str, help: str, description: str | None = None
) -> argparse.ArgumentParser:
    """Add a subcommand with the common options (``--arm FILE``, ``--debug``).

    Args:
        subparsers: what ``parser.add_subparsers()`` returned.
        name: the subcommand's name.
        help: one line for ``softmpc --help``.
        description: the subcommand's ``--help`` text (default: ``help``).

    Returns:
        The subcommand's parser, to add its own options to.
    """
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name,
        help=help,
        description=description or help,
        parents=[_common_options()],
    )
    return parser


def load_arm_option(args: argparse.Namespace) -> SoftArm:
    """The arm named by ``--arm FILE``, or the paper's arm when the option is absent."""
    path = getattr(args, "arm", None)
    if path is None:
        return PAPER_ARM
    from softmpc.io.arm_file import load_arm

    return load_arm(path)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def _add_simulation_options(parser: argparse.ArgumentParser, t_final_help: str) -> None:
    parser.add_argument(
        "--t-final",
        type=_positive_float,
        default=3.0,
        metavar="S",
        help=f"{t_final_help} (default: 3)",
    )
    parser.add_argument(
        "--physics-dt",
        type=_positive_float,
        default=None,
        metavar="S",
        help="plant integration step [s], dividing the 1 ms control period "
        "(default: softmpc.default_physics_step of the arm; `softmpc info` shows it)",
    )


def _progress_wanted() -> bool:
    return sys.stderr.isatty() and sys.stdout.isatty()


# --- reproduce -------------------------------------------------------------------------


def add_reproduce_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """``softmpc reproduce``: the paper's Figs. 4-11, metrics.json, metrics.md, replays."""
    parser = add_command_parser(
        subparsers,
        "reproduce",
        help="reproduce the paper: both scenarios x both controllers, figures 4-11, metrics",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        metavar="DIR",
        help="output folder (default: results)",
    )
    parser.add_argument(
        "--force", action="store_true", help="replace an existing output folder when done"
    )
    _add_simulation_options(parser, "simulated time of each scenario [s], as in the paper")
    parser.add_argument("--no-replay", action="store_true", help="skip the HTML replays (faster)")
    parser.add_argument(
        "--no-extended",
        action="store_true",
        help="skip the extended comparison beyond the paper (15 more runs; much faster)",
    )
    return parser


def _run_reproduce(args: argparse.Namespace) -> int:
    from softmpc.studies import paper as reproduce

    arm = load_arm_option(args)
    total = reproduce.step_count(replays=not args.no_replay, extended=not args.no_extended)
    with _Progress(enabled=_progress_wanted(), total=total) as bar:
        report = reproduce.reproduce(
            args.out,
            arm=arm,
            t_final=args.t_final,
            physics_dt=args.physics_dt,
            force=args.force,
            replays=not args.no_replay,
            progress=bar.step,
            extended=not args.no_extended,
        )
    print(f"wrote {len(report.files)} files to {report.out}/:")
    for path in report.files:
        print(f"  {path.relative_to(report.out)}")
    for note in report.notes:
        print(f"note: {note}")
    print()
    print(report.markdown)
    return 0


class _Progress:
    """A tqdm bar on a terminal, nothing otherwise; ``step(label)`` advances it."""

    def __init__(self, *, enabled: bool, total: int) -> None:
        self._bar: Any = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="step", file=sys.stderr, leave=False)

    def step(self, label: str) -> None:
        if self._bar is not None:
            self._bar.set_description(label)
            self._bar.update(1)

    def __enter__(self) -> _Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.close()


# --- run -------------------------------------------------------------------------------


def add_run_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """``softmpc run``: one scenario with one controller."""
    from softmpc.controllers import CONTROLLERS
    from softmpc.references import SCENARIOS

    parser = add_command_parser(
        subparsers, "run", help="one closed-loop run: a scenario with a controller"
    )
    parser.add_argument(
        "--scenario",
        required=True,
        choices=sorted(SCENARIOS),
        help="the reference: ramp (eq. 50) or sine (eq. 52)",
    )
    parser.add_argument(
        "--controller",
        required=True,
        choices=sorted(CONTROLLERS),
        help="mpc (analytic MPC, eq. 51 weights) or pid (Kp=4, Ki=1, Kd=0)",
    )
    _add_simulation_options(parser, "simulated time [s]")
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="save the result (.npz) and its figures here"
    )
    parser.add_argument("--html", type=Path, metavar="FILE", help="write an HTML replay")
    parser.add_argument(
        "--force", action="store_true", help="replace an existing --out folder or --html file"
    )
    return parser


def _run_run(args: argparse.Namespace) -> int:
    from softmpc.studies import run as reproduce

    arm = load_arm_option(args)
    # Refuse existing outputs before simulating, not after.
    for dest in (args.out, args.html):
        if dest is not None and dest.exists() and not args.force:
            raise OutputExistsError(f"{dest} exists already; refusing to overwrite it")
    result = reproduce.run_scenario(
        args.scenario,
        args.controller,
        arm=arm,
        t_final=args.t_final,
        physics_dt=args.physics_dt,
    )
    metrics = reproduce.result_metrics(result)
    print(f"{args.scenario} / {args.controller}, t_final = {args.t_final:g} s:")
    print(json.dumps(metrics, indent=2))
    if args.out is not None:
        files = reproduce.write_run(
            result,
            args.out,
            name=f"{args.scenario}_{args.controller}",
            label=args.controller,
            force=args.force,
        )
        print(f"wrote {', '.join(str(f) for f in files)}")
    if args.html is not None:
        path = reproduce.write_replay_file(result, arm, args.html, force=args.force)
        print(f"wrote {path}")
    return 0


# --- urdf ------------------------------------------------------------------------------


def add_urdf_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """``softmpc urdf``: the URDF of the arm's rigid RPPR equivalent."""
    parser = add_command_parser(
        subparsers, "urdf", help="write the URDF of the arm's rigid RPPR equivalent"
    )
    parser.add_argument("--out", type=Path, metavar="FILE", help="file to write (default: stdout)")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")
    return parser


def _run_urdf(args: argparse.Namespace) -> int:
    from softmpc._atomic import staged_file
    from softmpc.model.urdf import build_urdf

    text = build_urdf(load_arm_option(args))
    if args.out is None:
        sys.stdout.write(text)
        return 0
    with staged_file(args.out, force=args.force) as tmp:
        tmp.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


# --- info ------------------------------------------------------------------------------


def add_info_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """``softmpc info``: the model's summary."""
    return add_command_parser(
        subparsers,
        "info",
        help="the arm's summary: segments, rigid DOFs, M(0), time constants, stable step",
    )


def _run_info(args: argparse.Namespace) -> int:
    from softmpc.model.dynamics import CurvatureDynamics
    from softmpc.sim.loop import default_physics_step, fastest_time_constant, max_stable_step

    arm = load_arm_option(args)
    dyn = CurvatureDynamics(arm)
    source = getattr(args, "arm", None) or "the paper's arm (Table III)"
    print(f"arm: {source}")
    print(f"gravity [m/s²]: {list(arm.gravity)}")
    print(_segment_table(arm))
    print(f"curvature DOFs n: {dyn.n}; rigid RPPR equivalent DOFs (4n): {dyn.rigid_dof}")
    print("M(q = 0) [kg·m²]:")
    for row in dyn.mass_matrix(np.zeros(dyn.n)):
        print("  " + "  ".join(f"{x:12.6e}" for x in row))
    fastest = fastest_time_constant(dyn, np.zeros(dyn.n))
    max_step = max_stable_step(dyn, np.zeros(dyn.n))
    print(f"fastest time constant of the plant at q = 0: {fastest:.4g} s")
    print(
        f"largest stable Dormand-Prince 5 physics step at q = 0: {max_step:.4g} s"
        f" (the paper's 1 ms step is {'stable' if max_step > 1e-3 else 'unstable'})"
    )
    print(f"default physics step of softmpc.simulate: {default_physics_step(dyn):.4g} s")
    return 0


def _segment_table(arm: SoftArm) -> str:
    header = (
        "segment  length [m]  mass [kg]  stiffness [N·m/rad]  damping [N·m·s/rad]  inertia [kg·m²]"
    )
    rows = [header]
    for i, s in enumerate(arm.segments, start=1):
        rows.append(
            f"{i:>7}  {s.length:>10.4g}  {s.mass:>9.4g}  {s.stiffness:>19.4g}  "
            f"{s.damping:>19.4g}  {s.inertia:>15.4g}"
        )
    return "\n".join(rows)


# --- view ------------------------------------------------------------------------------


def add_view_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """``softmpc view``: simulate, then play the run in a live meshcat viewer."""
    from softmpc.controllers import CONTROLLERS
    from softmpc.references import SCENARIOS

    parser = add_command_parser(
        subparsers, "view", help="simulate a run and play it in the live meshcat viewer"
    )
    parser.add_argument(
        "--scenario", default="ramp", choices=sorted(SCENARIOS), help="(default: ramp)"
    )
    parser.add_argument(
        "--controller", default="mpc", choices=sorted(CONTROLLERS), help="(default: mpc)"
    )
    _add_simulation_options(parser, "simulated time [s]")
    parser.add_argument("--loop", action="store_true", help="replay until Ctrl-C")
    parser.add_argument(
        "--speed", type=_positive_float, default=1.0, help="playback speed (default: 1)"
    )
    return parser


def _run_view(args: argparse.Namespace) -> int:
    from softmpc.studies import run as reproduce

    arm = load_arm_option(args)
    try:
        from softmpc.viz.viewer import LiveViewer
    except ImportError as exc:
        raise SoftMPCError(f"the live viewer is not available: {exc}") from exc
    result = reproduce.run_scenario(
        args.scenario, args.controller, arm=arm, t_final=args.t_final, physics_dt=args.physics_dt
    )
    try:
        with LiveViewer(arm) as viewer:
            print(f"viewer: {viewer.url}  (Ctrl-C to stop)", flush=True)
            viewer.play(result, speed=args.speed, loop=args.loop)
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
        return 130
    return 0


# --- sweep -----------------------------------------------------------------------------


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def add_sweep_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """``softmpc sweep``: a parameter sweep / Monte Carlo study on Dask (docs/sweeps.md)."""
    parser = add_command_parser(
        subparsers,
        "sweep",
        help="run a sweep or Monte Carlo study (TOML) on a local Dask cluster or a scheduler",
    )
    parser.add_argument("study", type=Path, metavar="STUDY.toml", help="the study file")
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output folder (default: sweeps/<study file name>; results/ belongs to reproduce)",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786"
    )
    where.add_argument(
        "--workers",
        type=_non_negative_int,
        metavar="N",
        help="worker processes of the local cluster (default: one per core; 0: serial)",
    )
    where.add_argument("--serial", action="store_true", help="run in this process (= --workers 0)")
    journal = parser.add_mutually_exclusive_group()
    journal.add_argument(
        "--resume", action="store_true", help="continue the journal in --out: run missing points"
    )
    journal.add_argument(
        "--force", action="store_true", help="discard an existing journal in --out and start over"
    )
    return parser


def _run_sweep(args: argparse.Namespace) -> int:
    import contextlib
    import dataclasses

    from softmpc.studies import sweep

    study = sweep.load_study(args.study)
    if getattr(args, "arm", None) is not None:
        study = dataclasses.replace(study, arm=load_arm_option(args))
    out = args.out if args.out is not None else Path("sweeps") / args.study.stem
    workers = 0 if args.serial else args.workers
    with contextlib.ExitStack() as stack:
        bar: list[_Progress] = []

        def on_start(todo: int, total: int) -> None:
            print(f"{study.name}: {todo} of {total} points to run, output in {out}/", flush=True)
            bar.append(stack.enter_context(_Progress(enabled=_progress_wanted(), total=todo)))

        def on_row(row: dict[str, Any]) -> None:
            bar[0].step(f"{row['controller']} #{row['index']}")

        try:
            outcome = sweep.run_study(
                study,
                out,
                workers=workers,
                scheduler=args.scheduler,
                resume=args.resume,
                force=args.force,
                on_row=on_row,
                on_start=on_start,
            )
        except KeyboardInterrupt:
            stack.close()
            print(
                f"{PROG}: interrupted; finished points are in {out / sweep.JOURNAL_NAME}, "
                "continue with --resume",
                file=sys.stderr,
            )
            return 130
    rate = outcome.n_run / outcome.elapsed if outcome.elapsed > 0 else float("nan")
    print(
        f"ran {outcome.n_run} points in {outcome.elapsed:.1f} s ({rate:.2f} simulations/s); "
        f"{len(outcome.rows)} rows, {outcome.n_failed} failed"
    )
    for path in outcome.files.values():
        print(f"wrote {path}")
    print()
    print(sweep.summary_markdown(sweep.summarize(study, outcome.rows)))
    return 0


# --- the registry and main --------------------------------------------------------------

# --- bench -----------------------------------------------------------------------------


def add_bench_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """``softmpc bench``: timings of the model, controllers and simulator, and issue 7's targets."""
    parser = add_command_parser(
        subparsers,
        "bench",
        help="benchmark: dynamics, controller steps, the 3 s MPC ramp, a SymPy baseline",
        description="Measure (median of repeats after a warm-up) the bare Pinocchio calls, "
        "CurvatureDynamics for 2/4/8 segments, one MPC and one PID step, the paper's 3 s MPC "
        "ramp as a real-time factor with its accuracy, and a lambdified SymPy closed form; "
        "print a table with each performance target met or missed. The paper's arm is "
        "always used (--arm is ignored).",
    )
    parser.add_argument(
        "--quick", action="store_true", help="short measurements (a few seconds; noisier)"
    )
    parser.add_argument(
        "--repeats", type=int, default=None, metavar="N", help="timed repeats per figure"
    )
    parser.add_argument(
        "--sweep",
        action="store_true",
        help="also measure sweep throughput, serial vs a 2-worker local Dask cluster",
    )
    parser.add_argument(
        "--out", type=Path, default=None, metavar="FILE.json", help="also write the results"
    )
    return parser


def _run_bench(args: argparse.Namespace) -> int:
    from softmpc.bench.runner import format_table, run_benchmarks, settings_for, write_json

    settings = settings_for(quick=args.quick, repeats=args.repeats, sweep=args.sweep)
    results = run_benchmarks(
        settings, progress=lambda name: print(f"measuring {name} ...", file=sys.stderr)
    )
    print(format_table(results))
    if args.out is not None:
        print(f"wrote {write_json(results, args.out)}")
    return 0


COMMANDS: dict[str, tuple[AddParser, RunCommand]] = {
    "reproduce": (add_reproduce_parser, _run_reproduce),
    "run": (add_run_parser, _run_run),
    "urdf": (add_urdf_parser, _run_urdf),
    "info": (add_info_parser, _run_info),
    "sweep": (add_sweep_parser, _run_sweep),
    "view": (add_view_parser, _run_view),
    "bench": (add_bench_parser, _run_bench),
}
"""Subcommand name -> (function adding its parser, function running it)."""


def get_argument_parser() -> argparse.ArgumentParser:
    """The ``softmpc`` parser with every subcommand of :data:`COMMANDS`."""
    from softmpc import __version__

    parser = _ArgumentParser(
        prog=PROG,
        description="softmpc: model-based control of multi-segment soft bending actuators.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    parser.add_argument("--arm", type=Path, metavar="FILE", help="the arm as a TOML file")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add_parser, run in COMMANDS.values():
        add_parser(subparsers).set_defaults(run=run)
    return parser


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``softmpc`` command.

    Args:
        argv: the arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit code: 0 success, 2 bad usage or input, 1 other errors, 130 interrupted.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        parser = get_argument_parser()
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(f"{_one_line(exc)} (see {PROG} --help)", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help and --version exit through argparse
        return exc.code if isinstance(exc.code, int) else 0
    try:
        code: int = args.run(args)
        return code
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except OutputExistsError as exc:
        _report(exc, debug)
        hint = "" if getattr(args, "force", True) else " (use --force to replace it)"
        print(f"{PROG}: error: {_one_line(exc)}{hint}", file=sys.stderr)
        return 2
    except SoftMPCError as exc:
        _report(exc, debug)
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        _report(exc, debug)
        print(
            f"{PROG}: internal error: {type(exc).__name__}: {_one_line(exc)}"
            f"{'' if debug else ' (run again with --debug for the traceback)'}",
            file=sys.stderr,
        )
        return 1


def _report(exc: BaseException, debug: bool) -> None:
    if debug:
        traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
