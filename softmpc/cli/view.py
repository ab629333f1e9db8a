"""``softmpc view``: simulate one run, then play it in a live meshcat viewer."""

from __future__ import annotations

import argparse
import sys

from softmpc.cli.common import (
    Subparsers,
    add_hand_path_option,
    add_scenario_command,
    load_arm_option,
    positive_float,
    run_scenario_options,
)
from softmpc.cli.robot_options import add_robot_options, hybrid_from_args
from softmpc.errors import InvalidParameterError, SoftMPCError

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc view`` and its options."""
    parser = add_scenario_command(
        subparsers,
        "view",
        help="simulate a run and play it in the live meshcat viewer",
        required=False,
    )
    parser.add_argument("--loop", action="store_true", help="replay until Ctrl-C")
    parser.add_argument(
        "--speed", type=positive_float, default=1.0, help="playback speed (default: 1)"
    )
    add_robot_options(parser)
    add_hand_path_option(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """Simulate, serve the viewer on 127.0.0.1, play; 130 on Ctrl-C."""
    arm = load_arm_option(args)
    robot = hybrid_from_args(args, arm)
    if robot is None and args.hand_path is not None:
        raise InvalidParameterError("--hand-path needs --robot and --mount")
    try:
        from softmpc.viz.live import LiveViewer
    except ImportError as exc:
        raise SoftMPCError(f"the live viewer is not available: {exc}") from exc
    result = run_scenario_options(args, arm, robot)
    try:
        with LiveViewer(arm if robot is None else robot) as viewer:
            print(f"viewer: {viewer.url}  (Ctrl-C to stop)", flush=True)
            viewer.play(result, speed=args.speed, loop=args.loop)
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
        return 130
    return 0
