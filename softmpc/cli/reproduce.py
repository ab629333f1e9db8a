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
from softmpc.errors import OutputExistsError
from softmpc.model.arm import SoftArm

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc reproduce`` and its options."""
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
    add_simulation_options(parser, "simulated time of each scenario [s], as in the paper")
    parser.add_argument("--no-replay", action="store_true", help="skip the HTML replays (faster)")
    parser.add_argument(
        "--mcap", type=Path, metavar="DIR",
        help="also write each run of runs/ as DIR/<scenario>_<controller>.mcap (docs/logging.md)",
    )  # fmt: skip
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
    if args.mcap is not None and args.mcap.exists() and not args.force:
        raise OutputExistsError(
            f"output folder {args.mcap} exists already; refusing to overwrite it"
        )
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
    if args.mcap is not None:
        _write_mcaps(report.files, args.mcap, arm, force=args.force)
    print(f"wrote {len(report.files)} files to {report.out}/:")
    for path in report.files:
        print(f"  {path.relative_to(report.out)}")
    for note in report.notes:
        print(f"note: {note}")
    print()
    print(report.markdown)
    return 0


def _write_mcaps(files: list[Path], folder: Path, arm: SoftArm, *, force: bool) -> None:
    """Each run the study saved (its .npz) as an MCAP file in ``folder``, staged."""
    from softmpc._atomic import staged_directory
    from softmpc.io.mcap_log import save_mcap
    from softmpc.sim.result import SimulationResult

    runs = sorted(path for path in files if path.suffix == ".npz")
    with staged_directory(folder, force=force) as tmp:
        for path in runs:
            settings = {"study": "reproduce", "run": path.stem}
            save_mcap(SimulationResult.load_npz(path), tmp / f"{path.stem}.mcap", arm,
                      settings=settings)  # fmt: skip
    print(f"wrote {len(runs)} MCAP files to {folder}/")
