"""``softmpc urdf``: the URDF of the arm's rigid RPPR equivalent."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from softmpc.cli.common import Subparsers, add_command_parser, load_arm_option

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc urdf`` and its options."""
    parser = add_command_parser(
        subparsers, "urdf", help="write the URDF of the arm's rigid RPPR equivalent"
    )
    parser.add_argument("--out", type=Path, metavar="FILE", help="file to write (default: stdout)")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")
    return parser


def run(args: argparse.Namespace) -> int:
    """Write :func:`softmpc.build_urdf` of the arm to stdout or ``--out`` (atomically)."""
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
