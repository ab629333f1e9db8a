"""``softmpc reproduce``: the paper's Figs. 4-11, metrics.json, metrics.md, replays."""

from __future__ import annotations

import argparse
from pathlib import Path

from softmpc.cli.common import (
    Progress,
    Subparsers,
    add_command_parser,
    add_simulation_options,
    load_arm_option,
    progress_wanted,
)
from softmpc.cli.options import add_output_option

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc reproduce`` and its options."""
    parser = add_command_parser(
        subparsers,
        "reproduce",
        help="reproduce the paper: both scenarios x both controllers, figures 4-11, metrics",
    )
    add_output_option(
        parser,
        "--out",
        kind="folder",
        help="output folder (default: results)",
        default_from=lambda args: Path("results"),
    )
    add_simulation_options(parser, "simulated time of each scenario [s], as in the paper")
    parser.add_argument("--no-replay", action="store_true", help="skip the HTML replays (faster)")
    parser.add_argument(
        "--no-extended",
        action="store_true",
        help="skip the extended comparison beyond the paper (15 more runs; much faster)",
    )
    parser.add_argument(
        "--no-nmpc",
        action="store_true",
        help="skip the NonlinearMPC study (the ramp, a grasp around an obstacle and the "
        "ramp through lagging chambers, against the paper's MPC)",
    )
    actuation = parser.add_mutually_exclusive_group()
    actuation.add_argument(
        "--no-actuation",
        action="store_true",
        help="skip the pressure-actuation study (its quick preset: the ramp through chambers "
        "lagging 0, 20, 50 ms with every controller, and one valve)",
    )
    actuation.add_argument(
        "--full-actuation",
        action="store_true",
        help="run the full pressure-actuation study (both scenarios, lags 0-50 ms, 9 valves; "
        "several minutes; docs/actuation.md)",
    )
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the paper's study (:func:`softmpc.studies.paper.reproduce`) and print its table."""
    from softmpc.studies import paper

    arm = load_arm_option(args)
    actuation = None if args.no_actuation else "full" if args.full_actuation else "quick"
    total = paper.step_count(
        replays=not args.no_replay,
        extended=not args.no_extended,
        actuation=actuation,
        nmpc=not args.no_nmpc,
    )
    with Progress(enabled=progress_wanted(), total=total) as bar:
        report = paper.reproduce(
            args.out,
            arm=arm,
            t_final=args.t_final,
            physics_dt=args.physics_dt,
            force=args.force,
            replays=not args.no_replay,
            progress=bar.step,
            extended=not args.no_extended,
            actuation=actuation,
            nmpc=not args.no_nmpc,
        )
    print(f"wrote {len(report.files)} files to {report.out}/:")
    for path in report.files:
        print(f"  {path.relative_to(report.out)}")
    for note in report.notes:
        print(f"note: {note}")
    print()
    print(report.markdown)
    return 0
