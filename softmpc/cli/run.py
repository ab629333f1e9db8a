"""``softmpc run``: one scenario with one registered controller; metrics, files, replay."""

from __future__ import annotations

import argparse
import json

from softmpc.cli.common import (
    Subparsers,
    add_hand_path_option,
    add_scenario_command,
    load_arm_option,
    run_scenario_options,
    scenario_hand,
)
from softmpc.cli.options import add_output_option
from softmpc.cli.robot_options import add_robot_options, hybrid_from_args
from softmpc.errors import InvalidParameterError

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc run`` and its options."""
    parser = add_scenario_command(
        subparsers, "run", help="one closed-loop run: a scenario with a controller", required=True
    )
    add_output_option(
        parser, "--out", kind="folder", help="save the result (.npz) and its figures here"
    )
    add_output_option(parser, "--html", kind="file", help="write an HTML replay")
    add_output_option(
        parser,
        "--video",
        kind="file",
        help="write a video, FILE.mp4 or FILE.gif (meshcat in headless Chromium if "
        "installed, else matplotlib)",
    )
    parser.add_argument(
        "--video-renderer",
        choices=("auto", "browser", "matplotlib"),
        default="auto",
        help="how --video draws the frames (default: auto)",
    )
    add_output_option(
        parser, "--mcap", kind="file",
        help="write the run as an MCAP file (ROS 2 messages; Foxglove, ros2 bag; docs/logging.md)",
    )  # fmt: skip
    add_robot_options(parser)
    add_hand_path_option(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """Simulate, print the metrics as JSON, and write what ``--out``/``--html``/``--video``/
    ``--mcap`` ask (each checked before the simulation)."""
    from softmpc.studies import run as single

    arm = load_arm_option(args)
    robot = hybrid_from_args(args, arm)
    if robot is None and args.hand_path is not None:
        raise InvalidParameterError("--hand-path needs --robot and --mount")
    if robot is not None and args.video is not None:
        raise InvalidParameterError(
            "--video draws the arm alone; with --robot write an HTML replay (--html)"
        )
    hand = scenario_hand(args.scenario, arm)
    if hand is not None and args.video is not None:
        raise InvalidParameterError(
            f"--video draws the arm alone; the {args.scenario} scenario drives "
            f"{len(hand.arms)} fingers: write an HTML replay (--html)"
        )
    # check_paths has checked the outputs' paths; what writing them needs is checked
    # before simulating too.
    if args.video is not None:
        from softmpc.viz.video import check_video_path

        check_video_path(args.video)
    result = run_scenario_options(args, arm, robot)
    where = "" if robot is None else f" on {robot!r}"
    print(f"{args.scenario} / {args.controller}{where}, t_final = {args.t_final:g} s:")
    print(json.dumps(single.result_metrics(result), indent=2))
    if args.out is not None:
        files = single.write_run(
            result,
            args.out,
            name=f"{args.scenario}_{args.controller}",
            label=args.controller,
            force=args.force,
        )
        print(f"wrote {', '.join(str(f) for f in files)}")
    if args.html is not None:
        drawn = robot if robot is not None else arm if hand is None else hand
        path = single.write_replay_file(result, drawn, args.html, force=args.force)
        print(f"wrote {path}")
    if args.mcap is not None:
        from softmpc.io.mcap_log import save_mcap

        settings = {"scenario": args.scenario, "controller": args.controller,
                    "t_final": args.t_final, "tau_limit": args.tau_limit}  # fmt: skip
        logged = robot if robot is not None else arm if hand is None else hand
        path = save_mcap(result, args.mcap, logged, settings=settings)
        print(f"wrote {path}")
    if args.video is not None:
        from softmpc.viz.video import write_video

        path = write_video(result, arm, args.video, renderer=args.video_renderer)
        print(f"wrote {path}")
    return 0
