"""``softmpc urdf``: the URDF of the arm's rigid RPPR equivalent, alone or on a robot.

With ``--robot`` and ``--mount`` it writes the robot's own URDF with the arm appended: the
arm's links and joints prefixed ``arm0_``, attached by a fixed joint ``arm0_mount`` from
the link holding the mount frame, whose origin is the frame's placement in that link
composed with ``--placement``.
"""

from __future__ import annotations

import argparse
import sys

from softmpc.cli.common import Subparsers, add_command_parser, load_arm_option
from softmpc.cli.options import add_output_option
from softmpc.cli.robot_options import add_robot_options, hybrid_from_args

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc urdf`` and its options."""
    parser = add_command_parser(
        subparsers,
        "urdf",
        help="write the URDF of the arm's rigid equivalent (RPPR chains, or a spatial "
        "arm's eight-joint chains)",
    )
    add_output_option(parser, "--out", kind="file", help="file to write (default: stdout)")
    add_robot_options(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """Write :func:`softmpc.build_urdf` of the arm, or the robot carrying it
    (:meth:`softmpc.HybridRobot.urdf`), to stdout or ``--out`` (atomically)."""
    from softmpc._atomic import staged_file
    from softmpc.model.urdf import build_urdf

    arm = load_arm_option(args)
    robot = hybrid_from_args(args, arm, backend="numpy")
    text = build_urdf(arm) if robot is None else robot.urdf()
    if args.out is None:
        sys.stdout.write(text)
        return 0
    with staged_file(args.out, force=args.force) as tmp:
        tmp.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return 0
