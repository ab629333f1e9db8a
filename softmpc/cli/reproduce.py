"""``softmpc reproduce``: every study of the registry into one folder (figures, metrics, replays).

The study switches come from :data:`softmpc.studies.STUDIES`: ``--no-<name>`` skips a study
tagged ``reproduce``, ``--<name>`` runs one that is not, and a study's own switches
(``--full-actuation``) run it with their options; a study's switches are mutually
exclusive.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from softmpc.cli.common import (
    Progress,
    Subparsers,
    add_command_parser,
    add_simulation_options,
    load_arm_option,
    progress_wanted,
)
from softmpc.cli.options import add_output_option
from softmpc.model.arm import SoftArm

__all__ = ["add_parser", "run", "studies_from_args"]

_SKIP, _RUN = "skip", "run"
"""What a study's switch asks for (its ``dest`` holds one of these or a switch's flag)."""


def _dest(name: str) -> str:
    return f"study:{name}"


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc reproduce`` and its options, a switch per registered study."""
    from softmpc.studies import REPRODUCE, STUDIES

    parser = add_command_parser(
        subparsers,
        "reproduce",
        help="reproduce the paper: both scenarios x both controllers, figures 4-11, metrics, "
        "and the studies beyond it",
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
    add_output_option(
        parser, "--mcap", kind="folder",
        help="also write each run of runs/ as DIR/<scenario>_<controller>.mcap (docs/logging.md)",
    )  # fmt: skip
    for name, study in STUDIES.items():
        group = parser.add_mutually_exclusive_group()
        if REPRODUCE in study.tags:
            flag, const, verb = f"--no-{name}", _SKIP, "skip"
        else:
            flag, const, verb = f"--{name}", _RUN, "also run"
        group.add_argument(
            flag,
            dest=_dest(name),
            action="store_const",
            const=const,
            help=f"{verb} {study.description}",
        )
        for switch, spec in study.switches.items():
            group.add_argument(
                f"--{switch}", dest=_dest(name), action="store_const", const=switch, help=spec.help
            )
    return parser


def studies_from_args(args: argparse.Namespace) -> tuple[list[str], dict[str, Mapping[str, Any]]]:
    """The studies the switches choose, and the options their own switches set."""
    from softmpc.studies import REPRODUCE, STUDIES

    names: list[str] = []
    options: dict[str, Mapping[str, Any]] = {}
    for name, study in STUDIES.items():
        asked = getattr(args, _dest(name), None)
        if asked == _SKIP or (asked is None and REPRODUCE not in study.tags):
            continue
        names.append(name)
        switch = study.switches.get(str(asked))
        if switch is not None:
            options[name] = switch.options
    return names, options


def run(args: argparse.Namespace) -> int:
    """Run the chosen studies (:func:`softmpc.studies.reproduce`) and print their tables."""
    from softmpc.studies import reproduce, step_count

    arm = load_arm_option(args)
    studies, options = studies_from_args(args)
    total = step_count(studies, options=options, replays=not args.no_replay)
    with Progress(enabled=progress_wanted(), total=total) as bar:
        report = reproduce(
            args.out,
            arm=arm,
            t_final=args.t_final,
            physics_dt=args.physics_dt,
            force=args.force,
            replays=not args.no_replay,
            progress=bar.step,
            studies=studies,
            options=options,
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
