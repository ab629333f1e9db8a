"""``softmpc view``: simulate one run (or read a recording), then play it in a live meshcat
viewer or stream it to Foxglove."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from softmpc.cli.common import (
    Subparsers,
    add_hand_path_option,
    add_scenario_command,
    load_arm_option,
    positive_float,
    run_scenario_options,
    scenario_hand,
)
from softmpc.cli.options import port_number
from softmpc.cli.robot_options import add_robot_options, hybrid_from_args
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import SoftArm
from softmpc.viz.server import LOOPBACK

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
    parser.add_argument(
        "recording", type=Path, nargs="?", default=None, metavar="FILE.mcap|BAG_DIR",
        help="play this recording instead of simulating (drawn with --arm, else the arm it "
        "carries, else the paper's)",
    )  # fmt: skip
    parser.add_argument(
        "--joint-topic", metavar="TOPIC", default=None,
        help="a recording's JointState topic (default: /joint_states, or the only one)",
    )  # fmt: skip
    parser.add_argument(
        "--foxglove", action="store_true",
        help="stream to Foxglove over its WebSocket protocol instead of the meshcat viewer "
        "(ws://127.0.0.1:PORT; the layout docs/foxglove/softmpc_layout.json)",
    )  # fmt: skip
    parser.add_argument(
        "--port", type=port_number, default=None, metavar="P",
        help="with --foxglove, the WebSocket port (default 8765; 0: a free one)",
    )  # fmt: skip
    parser.add_argument(
        "--host", default=LOOPBACK,
        help="with --foxglove, the address to listen on (default 127.0.0.1)",
    )  # fmt: skip
    parser.add_argument(
        "--allow-remote", action="store_true", help="with --foxglove, allow a non-loopback --host"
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
    if not args.foxglove and (args.port, args.host, args.allow_remote) != (None, LOOPBACK, False):
        raise InvalidParameterError("--port, --host and --allow-remote need --foxglove")
    if args.recording is None and args.joint_topic is not None:
        raise InvalidParameterError("--joint-topic applies to a recording (FILE.mcap|BAG_DIR)")
    if args.recording is not None and robot is not None:
        raise InvalidParameterError("a recording is played as it was recorded: drop --robot")
    if args.foxglove or args.recording is not None:
        return _play_elsewhere(args, arm, robot)
    from softmpc.viz.live import LiveViewer

    result = run_scenario_options(args, arm, robot)
    with LiveViewer(_drawn(args, arm, robot)) as viewer:
        print(f"viewer: {viewer.url}  (Ctrl-C to stop)", flush=True)
        return _played(lambda: viewer.play(result, speed=args.speed, loop=args.loop))


def _play_elsewhere(args: argparse.Namespace, arm: SoftArm, robot: Any) -> int:
    """A recording in the meshcat viewer, or a run or a recording streamed to Foxglove."""
    if args.recording is not None and getattr(args, "arm", None) is None:
        from softmpc.io.mcap_log import read_arm

        arm = read_arm(args.recording) or arm
    if not args.foxglove:
        from softmpc.io.ros_record import read_motion
        from softmpc.viz.live import LiveViewer

        motion = read_motion(args.recording, arm, joint_topic=args.joint_topic)
        with LiveViewer(arm) as viewer:
            print(f"viewer: {viewer.url}  (Ctrl-C to stop)", flush=True)
            return _played(lambda: viewer.play(motion, speed=args.speed, loop=args.loop))
    from softmpc.viz.foxglove import DEFAULT_PORT, FoxgloveViewer

    run = args.recording if args.recording is not None else run_scenario_options(args, arm, robot)
    port = DEFAULT_PORT if args.port is None else args.port
    drawn = arm if args.recording is not None else _drawn(args, arm, robot)
    with FoxgloveViewer(drawn, port=port, host=args.host, allow_remote=args.allow_remote) as viewer:
        viewer.advertise(run)
        print(f"foxglove: {viewer.url}  (in Foxglove: Open connection, Foxglove WebSocket; "
              "Ctrl-C to stop)", flush=True)  # fmt: skip
        return _played(lambda: viewer.play(run, speed=args.speed, loop=args.loop))


def _drawn(args: argparse.Namespace, arm: SoftArm, robot: Any) -> Any:
    """What a run shows: the robot carrying the arm, the scenario's hand, or the arm."""
    if robot is not None:
        return robot
    hand = scenario_hand(args.scenario, arm)
    return arm if hand is None else hand


def _played(play: Callable[[], object]) -> int:
    """0 once ``play`` returns, 130 on Ctrl-C."""
    try:
        play()
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
        return 130
    return 0
