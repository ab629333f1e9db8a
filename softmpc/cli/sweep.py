"""``softmpc sweep``: a parameter sweep or Monte Carlo study on Dask (docs/sweeps.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from softmpc.cli.common import (
    FAILED_EXIT,
    PROG,
    Progress,
    Subparsers,
    add_command_parser,
    load_arm_option,
    progress_wanted,
)
from softmpc.cli.options import add_input_argument, add_output_option, non_negative_int

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc sweep`` and its options."""
    parser = add_command_parser(
        subparsers,
        "sweep",
        help="run a sweep or Monte Carlo study (TOML) on a local Dask cluster or a scheduler",
    )
    add_input_argument(parser, "study", type=Path, metavar="STUDY.toml", help="the study file")
    add_output_option(
        parser,
        "--out",
        kind="folder",
        help="output folder (default: sweeps/<study file name>; results/ belongs to reproduce)",
        replace=False,
        default_from=lambda args: Path("sweeps") / args.study.stem,
        force=False,
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786"
    )
    where.add_argument(
        "--workers",
        type=non_negative_int,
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


def run(args: argparse.Namespace) -> int:
    """Run the study, journaled; 130 on Ctrl-C (finished points are kept); 3 when points
    failed (the table records why)."""
    import contextlib

    from softmpc.studies import sweep

    arm = load_arm_option(args) if getattr(args, "arm", None) is not None else None
    study = sweep.load_study(args.study, arm=arm)
    out = args.out
    workers = 0 if args.serial else args.workers
    with contextlib.ExitStack() as stack:
        bar: list[Progress] = []

        def on_start(todo: int, total: int) -> None:
            print(f"{study.name}: {todo} of {total} points to run, output in {out}/", flush=True)
            bar.append(stack.enter_context(Progress(enabled=progress_wanted(), total=todo)))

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
    if outcome.n_failed:
        print(
            f"{PROG} sweep: {outcome.n_failed} of {len(outcome.rows)} points failed (their "
            f"errors are in {out / 'table.csv'}, column error)",
            file=sys.stderr,
        )
        return FAILED_EXIT
    return 0
